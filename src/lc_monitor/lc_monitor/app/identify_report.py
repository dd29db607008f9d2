"""The HTML report of ``lcsim identify BAG --report DIR``: estimates, fit and closed-loop check.

Figures: the measured and simulated positions over the held-out slip windows (simulated with
the parameters fitted on the other windows), and the identified sliding friction curve F(v)
with the band its 95 % intervals span and the breakaway commands at v = 0. matplotlib is
imported inside :func:`write_identify_report` only (Agg).
"""

from __future__ import annotations

import html
import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lc_monitor.identify import IdentificationResult

__all__ = ["write_identify_report"]

FIG_HOLDOUT = "holdout.png"
FIG_FRICTION = "friction_curve.png"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return "-" if not math.isfinite(v) else f"{v:.6g}"
    return html.escape(str(v))


def write_identify_report(out: Mapping[str, Any], ident: IdentificationResult,
                          directory: str | Path, units: Any = None) -> Path:
    """Write ``index.html`` and its PNGs into ``directory``; return the HTML path.

    Parameters
    ----------
    out : mapping
        The command's JSON object (bag, joint, effort source, closed-loop check).
    ident : IdentificationResult
        What :func:`lc_monitor.identify.identify` found.
    directory : str or Path
        Created if missing.
    units : lc_monitor.units.Units, optional
        The joint's units (from its type); unknown: the axes name both (m or rad).
    """
    import matplotlib

    matplotlib.use("Agg")

    path = Path(directory)
    path.mkdir(parents=True, exist_ok=True)
    known = units is not None and units.known and units.position
    x_u, v_u, f_u = ((units.position, units.velocity, units.force) if known
                     else ("m or rad", "m/s or rad/s", "N or N·m"))
    figs = [_fig_holdout(ident, path / FIG_HOLDOUT, str(out.get("joint", "")), x_u),
            _fig_friction(ident, path / FIG_FRICTION, v_u, f_u)]
    rows = []
    for name, e in ident.estimates.items():
        ci = f"[{_fmt(e.ci95[0])}, {_fmt(e.ci95[1])}]" if e.ci95 else "-"
        value = _fmt(e.value) if e.identifiable else "<b>not identifiable</b>"
        rows.append(f"<tr><td>{html.escape(name)}</td><td>{value}</td><td>{_fmt(e.std)}</td>"
                    f"<td>{ci}</td><td>{html.escape(e.unit)}</td>"
                    f"<td>{html.escape(e.reason or e.method)}</td></tr>")
    check = _check_html(out.get("closed_loop"), out.get("check_skipped"))
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in ident.notes)
    imgs = "".join(f'<figure><img src="{n}" alt="{html.escape(c)}"><figcaption>'
                   f"{html.escape(c)}</figcaption></figure>" for n, c in figs if n)
    bag = html.escape(str(out.get("bag", "")))
    doc = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>lcsim identify: {bag}</title>
<style>body{{font-family:sans-serif;max-width:1000px;margin:auto}}td,th{{padding:2px 8px;
text-align:left;vertical-align:top}}figure{{display:inline-block;margin:8px}}
img{{max-width:100%}}</style></head><body>
<h1>Identification of {html.escape(str(out.get("joint", "")))} from {bag}</h1>
<p>{ident.samples} samples on {html.escape(str(out.get("topic", "")))}; effort from
{html.escape(str(out.get("effort_source", "")))}; velocity {html.escape(ident.velocity_source)};
model <b>{html.escape(ident.model)}</b>: {ident.windows} slip windows, {ident.breakaways}
breakaway ramps, position resolution {ident.position_resolution:.2g}.</p>
<h2>Estimates</h2>
<table><tr><th>parameter</th><th>value</th><th>std</th><th>95 % interval</th><th>unit</th>
<th>method / why not identifiable</th></tr>{"".join(rows)}</table>
<h2>Fit quality</h2>
<p>NRMSE of the positions {ident.nrmse_holdout:.3g} on the held-out last quarter of the slip
windows (fitted on the rest), {ident.nrmse_fit:.3g} on all.</p>
{f"<ul>{notes}</ul>" if notes else ""}
<h2>Closed-loop check</h2>
{check}
{imgs}
</body></html>
"""
    index = path / "index.html"
    index.write_text(doc)
    return index


def _check_html(chk: Mapping[str, Any] | None, skipped: str | None) -> str:
    if not chk:
        return f"<p>Not run{': ' + html.escape(skipped) if skipped else ''}.</p>"
    m, p = chk["measured"], chk["predicted"]
    rows = (f"<tr><td>measured in the bag</td><td>{_fmt(m['amplitude'])}</td>"
            f"<td>{_fmt(m['period'])}</td></tr>"
            f"<tr><td>identified model's orbit</td><td>{_fmt(p['amplitude'])}</td>"
            f"<td>{_fmt(p['period'])}</td></tr>")
    verdict = ""
    if "amplitude_rel_error" in chk:
        word = "agrees" if chk.get("agrees") else "DISAGREES"
        verdict = (f"<p>Relative errors: amplitude {chk['amplitude_rel_error']:+.2%}, period "
                   f"{chk['period_rel_error']:+.2%}: <b>{word}</b> (margin "
                   f"{chk.get('margin', float('nan')):.0%}).</p>")
    elif not p.get("found"):
        verdict = f"<p>No orbit of the identified loop: {html.escape(str(p.get('reason')))}</p>"
    return ("<table><tr><th>cycle</th><th>amplitude</th><th>period [s]</th></tr>"
            f"{rows}</table>{verdict}")


def _fig_holdout(ident: IdentificationResult, path: Path, joint: str, x_unit: str
                 ) -> tuple[str, str]:
    import matplotlib.pyplot as plt

    curves = ident.holdout_curves
    n = max(1, min(len(curves), 4))   # the first few held-out windows: readable panels
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n + 1, 3.2), squeeze=False)
    for ax, (t, xm, xs) in zip(axes[0], curves[:n], strict=False):
        ax.plot(t, xm, ".", ms=2, label="measured")
        ax.plot(t, xs, "-", lw=1.0, label="simulated")
        ax.set_xlabel("time t [s]")
        ax.set_ylabel(f"{joint} position x [{x_unit}]")
        ax.set_title(f"held-out slip at t = {t[0]:.4g} s", fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return (path.name, f"Held-out slip windows: measured positions and the identified model "
            f"simulated with the recorded effort (NRMSE {ident.nrmse_holdout:.3g})")


def _curve(model: str, params: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    from friction_plant.models import make_model

    p = dict(params)
    if "F_s" in p:
        p["F_s"] = max(p["F_s"], p["F_c"])
    return make_model(model, **p).steady_state_force(v)


def _fig_friction(ident: IdentificationResult, path: Path, v_unit: str, f_unit: str
                  ) -> tuple[str, str]:
    """F(v) at the estimate; the band is the envelope over the corners of the identifiable
    parameters' 95 % intervals (the others at their written values)."""
    import matplotlib.pyplot as plt

    fr = dict(ident.friction)
    # v > 0 only (the curve is odd), over the speeds the held-out slips reach, on a log axis
    # so that the Stribeck drop and the viscous slope both show.
    peaks = [float(np.max(np.abs(np.diff(xm) / np.diff(t)))) for t, xm, _ in
             ident.holdout_curves if t.size > 1]
    vmax = max(peaks) if peaks else 1.0
    vs = fr.get("v_s") or vmax * 1e-3
    vmax = max(vmax, 5.0 * vs)
    v = np.geomspace(vs * 1e-2, vmax, 600)
    f = _curve(ident.model, fr, v)
    key = {"sigma2": "sigma" if ident.model in ("coulomb", "stribeck") else "sigma2"}
    ranges = []
    for name, e in ident.estimates.items():
        k = key.get(name, name)
        if k in fr and e.ci95 and e.identifiable:
            ranges.append((k, (max(e.ci95[0], 0.0), e.ci95[1])))
    lo, hi = f.copy(), f.copy()
    for corner in itertools.product(*(r for _, r in ranges)):
        g = _curve(ident.model, fr | {k: c for (k, _), c in zip(ranges, corner, strict=True)}, v)
        lo, hi = np.minimum(lo, g), np.maximum(hi, g)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.fill_between(v, lo, hi, color="C0", alpha=0.25, label="95 % band")
    ax.plot(v, f, color="C0", lw=1.2, label=f"identified F(v) ({ident.model})")
    if ident.breakaway_brackets:
        br = np.array(ident.breakaway_brackets)
        ax.plot(np.full(len(br), v[0]), br.mean(axis=1), "x", color="C3",
                label="breakaway commands |u| (v = 0, drawn at the left edge)")
    ax.set_xscale("log")
    ax.set_xlabel(f"sliding velocity v [{v_unit}]")
    ax.set_ylabel(f"friction F [{f_unit}]")
    ax.set_title(f"identified sliding friction ({ident.model})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return (path.name, "Identified sliding friction F(v), v > 0 (it is odd), with its 95 % "
            "band and the commands at the breakaways")
