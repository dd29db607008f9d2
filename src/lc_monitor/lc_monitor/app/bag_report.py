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

__all__ = ["write_report"]


def _fmt(v: Any) -> str:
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


_VERDICT = {None: "no online monitor statuses to compare", True: "offline == online",
            False: "offline differs from online"}


def _joint_table(analysis: BagAnalysis) -> str:
    """One row per joint: samples, offline verdict, the online monitor's last status."""
    rows: list[tuple[Any, ...]] = []
    for joint, r in analysis.joints.items():
        st = r.status_object
        online = r.online or {}
        level = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}.get(online.get("level"), "-")
        rows.append((joint, r.samples, st.level, st.measured.amplitude, st.measured.period,
                     f"{level} {online.get('message', '')}".strip(), r.compared,
                     _VERDICT[r.equal]))
    for joint in analysis.without_samples:
        rows.append((joint, 0, "-", "-", "-", "-", 0, "no usable sample"))
    for joint, sts in analysis.online_only.items():
        rows.append((joint, "-", f"not in {analysis.topic}", "-", "-",
                     f"{sts[-1].level_name} {sts[-1].message}", 0, "-"))
    head = ("joint", "samples", "offline", "amplitude", "period [s]", "online (last)",
            "compared", "verdict")
    cells = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>"
                    for row in rows)
    return "<table><tr>" + "".join(f"<th>{h}</th>" for h in head) + f"</tr>{cells}</table>"


def _joint_section(result: AnalysisResult, out: Path, prefix: str, *, heading: bool) -> str:
    """The summary, the verdict, the values and the figures of one joint."""
    figs = _figures(result, out, prefix)
    off = result.offline
    rows = "".join(f"<tr><td>{html.escape(str(k))}</td><td>{_fmt(v)}</td>"
                   f"<td>{_fmt((result.online or {}).get(k, ''))}</td></tr>"
                   for k, v in flatten_params(off).items())
    verdict = {None: _VERDICT[None],
               True: f"offline == online ({result.compared} statuses compared)",
               False: f"offline differs from online: {len(result.mismatches)} differences"}
    imgs = "".join(f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption>'
                   f"{html.escape(c)}</figcaption></figure>" for n, c in figs)
    title = f"<h2>{html.escape(result.joint)}</h2>\n" if heading else ""
    return f"""{title}<p>Topic {html.escape(result.topic)}, joint {html.escape(result.joint)},
{result.samples} samples; scenario: {html.escape(str(result.scenario_name))}
({result.scenario_source}), {result.parameter_changes} parameter changes; core:
{html.escape(result.core)}.
{"<b>Recovered from a truncated file.</b>" if result.truncated else ""}
{f"<b>{result.gaps} gaps in the sample stamps (longest {result.longest_gap_s:.6g} s).</b>"
 if result.gaps else ""}
{f"<b>The recorder dropped {result.dropped} messages.</b>" if result.dropped else ""}</p>
<p><b>{html.escape(verdict[result.equal])}</b></p>
<table><tr><th>value</th><th>offline</th><th>online (last)</th></tr>{rows}</table>
{imgs}
"""


def _figures(result: AnalysisResult, out: Path, prefix: str) -> list[tuple[str, str]]:
    import matplotlib.pyplot as plt

    figs: list[tuple[str, str]] = []
    t, x = result.t, result.x
    off = result.offline

    def save(fig: Any, name: str, caption: str) -> None:
        fig.tight_layout()
        fig.savefig(out / (prefix + name), dpi=110)
        plt.close(fig)
        figs.append((prefix + name, caption))

    cut = result.gap_after  # never draw a line across a gap in the samples: NaN breaks it

    def broken(a: Any) -> Any:
        return np.insert(np.asarray(a, dtype=np.float64), cut + 1, np.nan) if len(cut) else a

    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(broken(t), broken(x), lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{result.joint} position")
    ax.grid(True, alpha=0.3)
    save(fig, "timeseries.png", "Position of the joint over time")

    v = result.v if result.v is not None else np.gradient(x, t) if len(t) > 2 else None
    if v is not None:
        fig, ax = plt.subplots(figsize=(5, 4.5))
        ax.plot(broken(x), broken(v), lw=0.5)
        ax.set_xlabel("x")
        ax.set_ylabel("v" if result.v is not None else "dx/dt (numerical)")
        ax.grid(True, alpha=0.3)
        save(fig, "phase.png", "Phase portrait")

    if result.friction is not None:
        fig, ax = plt.subplots(figsize=(5, 4.5))
        ax.plot(broken(x), broken(result.friction), lw=0.5)
        ax.set_xlabel("x")
        ax.set_ylabel("friction force [N]")
        ax.grid(True, alpha=0.3)
        save(fig, "friction_loop.png", "Friction force versus position (F–x loop)")

    if len(t) > 16:
        half = len(t) // 2  # the second half: the steady state, not the transient
        seg = x[half:] - np.mean(x[half:])
        dt = float(np.median(np.diff(t[half:])))
        spec = np.abs(np.fft.rfft(seg * np.hanning(len(seg))))
        w = 2 * np.pi * np.fft.rfftfreq(len(seg), dt)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.semilogy(w[1:], spec[1:] + 1e-300, lw=0.8)
        for key, style, label in (("omega", "--", "measured ω"),
                                  ("predicted_omega", ":", "predicted ω")):
            val = _find(off, key)
            if isinstance(val, int | float) and math.isfinite(val):
                ax.axvline(val, ls=style, color="k", label=label)
        ax.set_xlabel("ω [rad/s]")
        ax.set_ylabel("|X(ω)|")
        ax.set_xlim(0, min(w[-1], 20 * (_find(off, "omega") or 1.0)) if len(w) > 1 else None)
        ax.legend(loc="upper right") if ax.get_legend_handles_labels()[0] else None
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
    plot_nyquist(result.scenario, out / f"{prefix}nyquist.png",
                 float(omega) if isinstance(omega, int | float) and math.isfinite(omega) else None)
    return (f"{prefix}nyquist.png",
            "Nyquist plot of G(jω) with −1/N(A) of the scenario's friction model")
