"""The HTML report of an offline bag analysis (``lcsim analyze --report DIR``), every joint.

matplotlib is imported inside :func:`write_report` only.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lc_monitor.app.report import plot_nyquist
from lc_monitor.monitor.joints import topic_tokens
from lc_monitor.monitor.offline import AnalysisResult, BagAnalysis
from lc_monitor.params import flatten_params

__all__ = ["verdict", "write_report"]


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.6g}"
    return html.escape(str(v))


def write_report(analysis: BagAnalysis | AnalysisResult, directory: str | Path) -> Path:
    """Write ``index.html`` and its PNGs into ``directory``; return the HTML path.

    Figures per joint: time series, phase portrait, spectrum (measured and predicted frequency
    marked), the F–x loop when friction was recorded, and Nyquist with −1/N when a prediction
    with a loop model exists. Several joints: a table of every joint first, then one section
    per joint (its figures prefixed by the joint's topic token).
    """
    import matplotlib

    matplotlib.use("Agg")

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    results = ([analysis] if isinstance(analysis, AnalysisResult)
               else list(analysis.joints.values()))
    first = results[0]
    if len(results) == 1:
        body = _joint_section(first, out, "", heading=False)
        title = html.escape(first.bag)
        doc_body = f"<h1>Offline analysis of {title}</h1>\n{body}"
    else:
        assert isinstance(analysis, BagAnalysis)
        tokens = topic_tokens(analysis.joints)
        sections = "".join(_joint_section(r, out, tokens[r.joint] + "-", heading=True)
                           for r in results)
        doc_body = (f"<h1>Offline analysis of {html.escape(first.bag)}</h1>\n"
                    f"{_joint_table(analysis)}\n{sections}")
    doc = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>lcsim analyze: {html.escape(first.bag)}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:auto}}td{{padding:2px 8px}}
figure{{display:inline-block;margin:8px}}img{{max-width:100%}}</style></head><body>
{doc_body}
</body></html>
"""
    path = out / "index.html"
    path.write_text(doc)
    return path


def _joint_table(analysis: BagAnalysis) -> str:
    """One row per joint: samples, offline level and cycle (with units), the online monitor's
    last status, and whether the two agree."""
    rows: list[tuple[Any, ...]] = []
    same = {None: "— (no online statuses)", True: "yes", False: "no"}
    for joint, r in analysis.joints.items():
        st = r.status_object
        online = r.online or {}
        level = _LEVEL_NAMES.get(online.get("level"), _DASH)
        xu = r.units.suffix("position")
        amp = st.measured.amplitude
        rows.append((joint, r.samples, st.level,
                     _DASH if not math.isfinite(amp) else f"{amp:.5g}{xu}",
                     _show(st.measured.period, "num"),
                     f"{level} {online.get('message', '')}".strip(),
                     f"{same[r.equal]} ({r.compared} statuses)" if r.compared else same[r.equal]))
    for joint in analysis.without_samples:
        rows.append((joint, 0, _DASH, _DASH, _DASH, _DASH, "no usable sample"))
    for joint, sts in analysis.online_only.items():
        rows.append((joint, _DASH, f"not in {analysis.topic}", _DASH, _DASH,
                     f"{sts[-1].level_name} {sts[-1].message}", _DASH))
    head = ("joint", "samples", "offline status", "measured amplitude", "period [s]",
            "online monitor (last status)", "offline analysis = online monitor")
    cells = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>"
                    for row in rows)
    return "<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + f"</tr>{cells}</table>"


_LEVEL_NAMES = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
_DASH = "—"

#: The rows of a joint's table: (label, key of the monitor's key/values, how to show it).
#: Units in brackets come from the joint's type (``pos``, ``vel``).
_ROWS: tuple[tuple[str, str, str], ...] = (
    ("status", "level", "level"),
    ("message", "message", "text"),
    ("samples analysed", "samples", "int"),
    ("sustained oscillation detected", "detected", "bool"),
    ("measured amplitude, half peak-to-peak [{pos}]", "measured_amplitude", "num"),
    ("measured mean position [{pos}]", "measured_mean", "num"),
    ("measured period [s]", "measured_period", "num"),
    ("measured ω [rad/s]", "measured_omega", "num"),
    ("cycles measured", "measured_cycles", "int"),
    ("hunting (stick-slip) or commanded motion", "hunting_verdict", "text"),
    ("why", "hunting_reason", "text"),
    ("prediction (ok, pending: still computing, none, no_model)", "predicted_state", "text"),
    ("prediction method", "predicted_method", "text"),
    ("predicted amplitude [{pos}]", "predicted_amplitude", "num"),
    ("predicted period [s]", "predicted_period", "num"),
    ("predicted cycle stability", "predicted_stability", "text"),
    ("stick-slip map amplitude [{pos}]", "predicted_stick_slip_amplitude", "num"),
    ("stick-slip map error vs the exact orbit, amplitude",
     "predicted_stick_slip_amplitude_error_vs_orbit", "pct"),
    ("describing function amplitude [{pos}]", "predicted_df_amplitude", "num"),
)

#: Stick/slip statistics of the last cycle (shown when it was classified hunting).
_STICK_SLIP_ROWS: tuple[tuple[str, str, str], ...] = (
    ("stick phases per cycle", "hunting_dwell_count", "int"),
    ("time stuck [% of the period]", "hunting_dwell_fraction", "pct0"),
    ("longest stick [% of the period]", "hunting_longest_dwell", "pct0"),
    ("peak slip speed [{vel}]", "hunting_peak_speed", "num"),
    ("stuck below [{vel}]", "hunting_speed_threshold", "num"),
    ("hunting cycles classified", "hunting_cycles", "int"),
)


def _show(value: Any, how: str) -> str:
    """One table cell: numbers to 5 digits, OK/WARN names, "—" for what is not known."""
    if value is None or value == "" or (isinstance(value, float) and not math.isfinite(value)):
        return _DASH
    if how == "level":
        return _LEVEL_NAMES.get(int(value), str(value)) if not isinstance(value, str) else value
    if how == "bool":
        return "yes" if value else "no"
    if how in ("pct", "pct0") and isinstance(value, int | float):
        return f"{value:+.1%}" if how == "pct" else f"{value:.0%}"
    if how == "num" and isinstance(value, int | float):
        return f"{value:.5g}"
    return html.escape(str(value))


def _typed(result: AnalysisResult) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Offline and online values under the same keys (the monitor's key/values, typed)."""
    from lc_monitor.monitor.core import KEY_TYPES, parse_key_values, status_key_values

    off = parse_key_values(status_key_values(result.status_object))
    off["level"], off["message"] = result.offline.get("level"), result.offline.get("message")
    if result.online is None:
        return off, None
    on = parse_key_values({k: str(v) for k, v in result.online.items() if k in KEY_TYPES})
    on["level"], on["message"] = result.online.get("level"), result.online.get("message")
    return off, on


def _unit(units: Any, quantity: str) -> str:
    """The unit to print in brackets: ``unit unknown`` for a joint of unknown type, not ``-``."""
    return str(getattr(units, quantity)) if units.known else "unit unknown"


def verdict(result: AnalysisResult) -> str:
    """One sentence: what the joint did and whether the offline analysis equals the monitor."""
    off, _ = _typed(result)
    u = result.units
    xu = u.suffix("position")
    amp = f"{off.get('measured_amplitude') or math.nan:.4g}{xu}"
    if off.get("detected") and off.get("hunting_verdict") == "hunting":
        what = (f"hunting: a friction limit cycle of amplitude {amp}, period "
                f"{off.get('measured_period') or math.nan:.4g} s")
    elif off.get("detected"):
        what = (f"periodic motion ({off.get('hunting_verdict') or 'unclassified'}), not hunting: "
                f"amplitude {amp}")
    else:
        what = "no sustained oscillation"
    same = {None: "no online monitor statuses to compare",
            True: f"offline analysis equals the online monitor: yes ({result.compared} statuses "
                  "compared)",
            False: f"offline analysis equals the online monitor: no ({len(result.mismatches)} "
                   "differences)"}[result.equal]
    return f"{result.joint}: {what}; {same}."


def _table(result: AnalysisResult) -> str:
    off, on = _typed(result)
    u = result.units
    rows = list(_ROWS)
    if off.get("hunting_verdict") == "hunting":
        rows += _STICK_SLIP_ROWS
    head = "<tr><th></th><th>offline (this analysis)</th>" + \
        ("<th>online monitor (last status)</th>" if on is not None else "") + "</tr>"
    body = []
    for text, key, how in rows:
        name = text.format(pos=_unit(u, "position") or "-", vel=_unit(u, "velocity") or "-")
        cells = f"<td>{_show(off.get(key), how)}</td>"
        if on is not None:
            cells += f"<td>{_show(on.get(key), how)}</td>"
        body.append(f"<tr><th style='text-align:left'>{html.escape(name)}</th>{cells}</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _joint_section(result: AnalysisResult, out: Path, prefix: str, *, heading: bool) -> str:
    """The summary, the verdict, the values and the figures of one joint."""
    figs = _figures(result, out, prefix)
    imgs = "".join(f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption>'
                   f"{html.escape(c)}</figcaption></figure>" for n, c in figs)
    title = f"<h2>{html.escape(result.joint)}</h2>\n" if heading else ""
    return f"""{title}<p><b>{html.escape(verdict(result))}</b></p>
<p>Topic {html.escape(result.topic)}, joint {html.escape(result.joint)},
{result.samples} samples; scenario: {html.escape(str(result.scenario_name or _DASH))}
({html.escape(str(result.scenario_source or "none recorded"))}), {result.parameter_changes}
parameter changes.
{"<b>Recovered from a truncated file.</b>" if result.truncated else ""}
{f"<b>{result.gaps} gaps in the sample stamps (longest {result.longest_gap_s:.6g} s).</b>"
 if result.gaps else ""}
{f"<b>The recorder dropped {result.dropped} messages.</b>" if result.dropped else ""}</p>
{_table(result)}
{imgs}
"""


def _figures(result: AnalysisResult, out: Path, prefix: str) -> list[tuple[str, str]]:
    import matplotlib.pyplot as plt

    from lc_monitor.plotting import label

    figs: list[tuple[str, str]] = []
    t, x = result.t, result.x
    off, _ = _typed(result)
    u = result.units
    xu = u.suffix("position") if u.known else ""
    pos = label(f"{result.joint} position x", _unit(u, "position"))

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(out / (prefix + name), dpi=110)
        plt.close(fig)
        figs.append((prefix + name, caption))

    cut = result.gap_after  # never draw a line across a gap in the samples: NaN breaks it

    def broken(a: Any) -> Any:
        return np.insert(np.asarray(a, dtype=np.float64), cut + 1, np.nan) if len(cut) else a

    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(broken(t), broken(x), lw=0.8, label="position")
    A, mean = off.get("measured_amplitude"), off.get("measured_mean")
    if off.get("detected") and A is not None and mean is not None:
        ax.axhspan(mean - A, mean + A, color="tab:red", alpha=0.12,
                   label=f"measured cycle: mean ± A, A = {A:.4g}{xu}, "
                         f"T = {off.get('measured_period') or math.nan:.4g} s")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_xlabel(label("time t", "s"))
    ax.set_ylabel(pos)
    ax.set_title(f"{result.joint}: position over time")
    ax.grid(True, alpha=0.3)
    save(fig, "timeseries.png", "Position of the joint over time (the measured cycle shaded)")

    v = result.v if result.v is not None else np.gradient(x, t) if len(t) > 2 else None
    if v is not None:
        fig, ax = plt.subplots(figsize=(5, 4.5))
        ax.plot(broken(x), broken(v), lw=0.5)
        ax.set_xlabel(pos)
        ax.set_ylabel(label("velocity v" if result.v is not None else "dx/dt (numerical)",
                            _unit(u, "velocity")))
        ax.set_title(f"{result.joint}: phase portrait")
        ax.grid(True, alpha=0.3)
        save(fig, "phase.png", "Phase portrait")

    half = len(t) // 2  # loops: the second half, the steady state rather than the transient
    for arr, name, what, file in ((result.friction, "friction F", "Friction force",
                                   "friction_loop.png"),
                                  (result.effort, "effort u", "Effort (the command)",
                                   "effort_loop.png")):
        if arr is None:
            continue
        fig, ax = plt.subplots(figsize=(5, 4.5))
        ax.plot(broken(x)[half:] if not len(cut) else broken(x), broken(arr)[half:]
                if not len(cut) else broken(arr), lw=0.5)
        ax.set_xlabel(pos)
        ax.set_ylabel(label(name, _unit(u, "force")))
        ax.set_title(f"{result.joint}: {name.split()[0]} vs position"
                     + ("" if len(cut) else " (second half)"))
        ax.grid(True, alpha=0.3)
        save(fig, file, f"{what} versus position")

    if len(t) > 16:
        seg = x[half:] - np.mean(x[half:])
        dt = float(np.median(np.diff(t[half:])))
        win = np.hanning(len(seg))
        # single-sided amplitude: a sinusoid of amplitude a shows as a peak of height ~a
        spec = 2.0 * np.abs(np.fft.rfft(seg * win)) / max(float(win.sum()), 1e-300)
        w = 2 * np.pi * np.fft.rfftfreq(len(seg), dt)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.semilogy(w[1:], spec[1:] + 1e-300, lw=0.8)
        for key, style, text in (("measured_omega", "--", "measured ω"),
                                 ("predicted_omega", ":", "predicted ω")):
            val = off.get(key)
            if isinstance(val, int | float) and math.isfinite(val):
                ax.axvline(val, ls=style, color="k", label=f"{text} = {val:.4g} rad/s")
        ax.set_xlabel(label("angular frequency ω", "rad/s"))
        ax.set_ylabel(label("amplitude |X(ω)|", _unit(u, "position")))
        top = float(np.max(spec[1:])) if len(spec) > 1 else 0.0
        if top > 0:
            ax.set_ylim(top * 1e-6, top * 3)
        om = off.get("measured_omega")
        ax.set_xlim(0, min(w[-1], 20 * (om if isinstance(om, float) and om > 0 else 1.0))
                    if len(w) > 1 else None)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=8)
        ax.set_title(f"{result.joint}: amplitude spectrum, second half of the run")
        ax.grid(True, alpha=0.3)
        save(fig, "spectrum.png", "Amplitude spectrum of the second half of the run")

    nyq = _nyquist(result, out, prefix)
    if nyq:
        figs.append(nyq)
    return figs


def _find(d: Mapping[str, Any], key: str) -> Any:
    flat = flatten_params(d)
    if key in flat:
        return flat[key]
    for k, v in flat.items():
        if k.endswith("." + key) or k.endswith("_" + key):
            return v
    return None


def _nyquist(result: AnalysisResult, out: Path, prefix: str = "") -> tuple[str, str] | None:
    """Nyquist plot of the loop seen by the friction with −1/N(A) (the scenario report's
    figure), when the bag or the caller gave a loop model."""
    if result.scenario is None:
        return None
    omega = _find(result.offline, "predicted.omega") or _find(result.offline, "measured.omega")
    bag = Path(result.bag).name or result.bag
    plot_nyquist(result.scenario, out / f"{prefix}nyquist.png",
                 float(omega) if isinstance(omega, int | float) and math.isfinite(omega) else None,
                 title=f"Nyquist plot of G_x and -1/N: bag {bag}, joint {result.joint}")
    return (f"{prefix}nyquist.png",
            "Nyquist plot of G(jω) with −1/N(A) of the scenario's friction model")
