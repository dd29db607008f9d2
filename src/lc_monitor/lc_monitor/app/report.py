"""HTML report of a scenario: the paper audit (figures 2-5 of the paper redone, and a table of
the paper's numbers beside ours: eq. 23 as printed, the correct DF, the exact orbit, the
better-than-DF stick-slip map and the simulation).

Every number comes from the module that computes it for the rest of lcsim: the describing
functions and their roots from :func:`lc_monitor.predict.predict_scenario` (the DF table the
monitor and the bench use, and eq. 23 from :func:`lc_monitor.paper_audit.eq23_printed`), ``G_x``
from :mod:`lc_monitor.loop`, the paper's numbers from :data:`lc_monitor.paper_audit.PAPER_NUMBERS`.
Every sentence of the explanation is built from those results (:func:`explain`): a method that
finds no cycle is reported as such, and differences are the computed ones.

Amplitude convention everywhere: ``amplitude`` is half peak-to-peak of the position; the full
peak-to-peak is given beside it. The figures are PNG files next to ``index.html``; matplotlib is
imported lazily. Sections that do not apply to a scenario (the paper model's hysteresis figures
and eq. 23 for other friction models, orbit rows when the loop settles) are replaced by a note.
"""

from __future__ import annotations

import html
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from friction_plant import kernels
from lc_monitor.loop import LoopModel, scenario_loops
from lc_monitor.orbit import AMPLITUDE_CONVENTION, OrbitResult, find_orbit, simulate_continuous
from lc_monitor.paper_audit import PAPER_NUMBERS, eq23_printed
from lc_monitor.predict import (
    DEFAULT_BOX,
    DFSource,
    PredictionResult,
    predict_scenario,
    table_source,
)
from lc_monitor.scenario import Scenario
from lc_monitor.stickslip import StickSlipResult, stick_slip_cycle

__all__ = ["PassivityCheck", "Report", "build_report", "explain", "passivity", "plot_nyquist"]


@dataclass
class Report:
    """What :func:`build_report` wrote and computed."""

    index: Path
    figures: list[Path]
    rows: list[dict[str, Any]]
    notes: list[str]
    paragraphs: list[str] = field(default_factory=list)
    """The explanation's paragraphs, as printed (from :func:`explain`)."""
    data: dict[str, Any] = field(default_factory=dict)
    wall_time: float = math.nan


# ----------------------------------------------------------------------------------- numbers
def _preslide_scale(sc: Scenario) -> tuple[float, str] | None:
    p = sc.friction_params
    m = sc.make_friction()
    if m.kind == kernels.PAPER:
        return float(m.params["Z_b"]), "Z_b"
    if m.kind == kernels.LUGRE:
        return float(m.params["F_s"]) / float(m.params["sigma0"]), "F_s/sigma0"
    if m.kind == kernels.DAHL:
        return float(m.params["F_c"]) / float(m.params["sigma0"]), "F_c/sigma0"
    del p
    return None


def _hysteresis(sc: Scenario, A: float, omega: float = 1.0, periods: int = 3, n: int = 2000):
    model = sc.make_friction()
    S = np.ascontiguousarray(model.initial_state(batch=1))
    dt = 2 * math.pi / omega / n
    t = dt * np.arange(1, periods * n + 1)
    x = A * np.sin(omega * t)
    xprev = np.concatenate([[0.0], x[:-1]])
    F = np.empty_like(x)
    for k in range(x.size):
        F[k] = model.step(S, x[k : k + 1], (x[k : k + 1] - xprev[k]) / dt, dt)[0]
    return t, x, F


def _box(sc: Scenario) -> dict[str, tuple[float, float]]:
    return dict(sc.box or DEFAULT_BOX)


def _gx(sc: Scenario) -> LoopModel:
    return scenario_loops(sc, inputs=("position",))["position"]


@dataclass(frozen=True)
class PassivityCheck:
    """Where on the (A, w) grid a solution of ``1 + G_x N = 0`` is possible at all, by signs.

    ``G_x(jw)`` is in the closed upper half-plane only for ``w <= omega_upper = sqrt(i/d)``
    (``Im G_x = w (i - d w^2)/|D|^2``) and has ``Re G_x > 0`` only for ``w < sqrt(p/m)``; a
    passive position-input DF has ``Im N >= 0``, so ``-1/N`` is in the closed upper half-plane
    (second quadrant for ``Re N > 0``, first for ``Re N < 0``).
    """

    points: int
    """Grid points (A, w) of the DF table evaluated."""
    passive_points: int
    """Points with ``Im N >= -tol |N|``."""
    min_imag_ratio: float
    """Smallest ``Im N/|N|`` on the grid."""
    negative_real_points: int
    """Points with ``Re N < -tol |N|`` (``-1/N`` in the first quadrant)."""
    imaginary_points: int
    """Points with ``|Re N| <= tol |N|`` (``-1/N`` on the imaginary axis, e.g. Coulomb)."""
    tol: float
    """Relative tolerance of the sign tests (above the DF table's error)."""
    omega_upper: float
    """``sqrt(i/d)`` [rad/s] (inf for d = 0)."""
    omega_real: float
    """``sqrt(p/m)`` [rad/s]."""
    sign_allowed_points: int
    """Points where the signs of ``G_x`` and ``-1/N`` agree in both parts (a crossing is
    possible there by signs)."""
    min_residual_sign_allowed: float
    """Smallest ``|1 + G_x N|`` over those points (nan if none)."""


def passivity(sc: Scenario, source: DFSource, *, n: int = 40, tol: float = 1e-5
              ) -> PassivityCheck:
    """Evaluate the sign conditions of :class:`PassivityCheck` for the scenario's position DF
    ``source`` on an ``n x n`` log grid of the scenario's box (signs relative to ``tol |N|``)."""
    box = _box(sc)
    A = np.geomspace(*box["amplitude"], n)[None, :]
    W = np.geomspace(*box["omega"], n)[:, None]
    N = source.N(np.broadcast_to(A, (n, n)), np.broadcast_to(W, (n, n)))
    g = _gx(sc)(W[:, 0])[:, None]
    inv = -1.0 / N
    same = (np.sign(inv.real) == np.sign(g.real)) & (np.sign(inv.imag) == np.sign(g.imag))
    phi = np.abs(1.0 + g * N)
    gains = sc.gains
    return PassivityCheck(
        points=int(N.size), passive_points=int(np.sum(N.imag >= -tol * np.abs(N))),
        min_imag_ratio=float(np.min(N.imag / np.abs(N))),
        negative_real_points=int(np.sum(N.real < -tol * np.abs(N))),
        imaginary_points=int(np.sum(np.abs(N.real) <= tol * np.abs(N))), tol=tol,
        omega_upper=math.sqrt(gains.i / gains.d) if gains.d > 0 else math.inf,
        omega_real=math.sqrt(gains.p / sc.mass),
        sign_allowed_points=int(np.sum(same)),
        min_residual_sign_allowed=float(np.min(phi[same])) if np.any(same) else math.nan,
    )


# ----------------------------------------------------------------------------------- figures
def _fig_hysteresis(sc: Scenario, path: Path, scale: float, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    u = sc.units
    # x is drawn in milli-units (mm, mrad)
    xm, fu = (f"m{u.position}" if u.position else "10⁻³"), u.force or "-"
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for row, (fac, title) in enumerate(((3.0, f"A = 3 {label} > {label}"),
                                        (0.6, f"A = 0.6 {label} < {label}"))):
        t, x, F = _hysteresis(sc, fac * scale)
        ax = axes[row, 0]
        ax.plot(x * 1e3, F, lw=1.0)
        ax.set_xlabel(f"displacement x [{xm}]")
        ax.set_ylabel(f"friction F [{fu}]")
        ax.set_title(f"{sc.friction_model} friction-displacement loop, {title}")
        ax.grid(alpha=0.3)
        ax = axes[row, 1]
        (lx,) = ax.plot(t, x * 1e3, lw=1.0, color="tab:blue", label="displacement x")
        ax.set_ylabel(f"displacement x [{xm}]", color="tab:blue")
        ax.set_xlabel("time t [s]")
        twin = ax.twinx()  # x and F have different units: one axis each
        (lf,) = twin.plot(t, F, lw=1.0, color="tab:orange", label="friction F")
        twin.set_ylabel(f"friction F [{fu}]", color="tab:orange")
        ax.set_title("input x = A sin(t) and friction vs time")
        ax.legend(handles=[lx, lf], fontsize=8, loc="lower right")
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_nyquist(sc: Scenario, path: Path, orbit_omega: float | None, *,
                 title: str | None = None) -> None:
    """Nyquist plot of the scenario's ``G_x`` with the ``-1/N`` locus of its friction.

    The locus is the tabulated numerical DF that :func:`lc_monitor.predict.predict_scenario`
    solves with (:func:`lc_monitor.predict.table_source`, at ``w = orbit_omega`` or 1 rad/s); for
    the paper model also eq. 23 as printed (:func:`lc_monitor.paper_audit.eq23_printed`) and the
    paper's published point. ``G_x`` is written as its polynomials; a few frequencies of ``G_x``
    and the decades of amplitude on the locus are labelled with their units where the labels
    fit without overlapping (:func:`lc_monitor.plotting.place_labels`).

    Parameters
    ----------
    sc
        A mass + PID + friction scenario.
    path
        Where to write the PNG.
    orbit_omega
        Frequency of the DF locus [rad/s] (the orbit's, when known).
    title
        The left panel's title (default: the paper's fig. 4 for the paper model, else the
        scenario's name).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from lc_monitor.plotting import label, legend_below, place_labels, unit_ratio

    fig, axes = plt.subplots(1, 2, figsize=(13, 7.0), layout="constrained")
    G = _gx(sc)
    w = np.geomspace(0.02, 50.0, 1500)
    g = G(w)
    model = sc.make_friction()
    box = _box(sc)
    src = table_source(model, "position", box)
    A = np.geomspace(*box["amplitude"], 60)
    wd = orbit_omega if orbit_omega else 1.0
    with np.errstate(divide="ignore", invalid="ignore"):  # N = 0: no point on the locus
        loc = -1.0 / src.N(A, np.full_like(A, wd))
    u = sc.units
    xu = f" {u.position}" if u.position else ""
    decades = [10.0 ** k for k in range(math.ceil(math.log10(box["amplitude"][0]) - 1e-9),
                                        math.floor(math.log10(box["amplitude"][1]) + 1e-9) + 1)]
    with np.errstate(divide="ignore", invalid="ignore"):
        loc_marks = -1.0 / src.N(np.asarray(decades), np.full(len(decades), wd))
    is_paper = model.kind == kernels.PAPER
    pn = PAPER_NUMBERS
    labels: list[tuple[Any, list[tuple[float, float]], list[str], str]] = []
    for ax, lim in ((axes[0], 1.3 * float(np.max(np.abs(g)))),
                    (axes[1], 0.13 * float(np.max(np.abs(g))))):
        ax.plot(g.real, g.imag, "k-", lw=1.5, label=f"{G.formula} = X/(-F)")
        w_marks = [wm for wm in (0.1, 0.3, 1.0, 5.0) if abs(complex(G(wm))) < lim]
        gm = G(np.asarray(w_marks, float))
        ax.plot(gm.real, gm.imag, "k.", ms=5)
        labels.append((ax, [(z.real, z.imag) for z in gm],
                       [f"ω = {wm:g} rad/s" for wm in w_marks], "k"))
        ax.plot(loc.real, loc.imag, "b--", lw=1.2,
                label=f"-1/N, numerical DF of the {sc.friction_model} model (ω = {wd:.3g} "
                      "rad/s), as lcsim predict")
        keep = [(a, z) for a, z in zip(decades, loc_marks, strict=True)
                if np.isfinite(z) and abs(z.real) < lim and abs(z.imag) < lim]
        labels.append((ax, [(z.real, z.imag) for _, z in keep],
                       [f"A = {a:g}{xu}" for a, _ in keep], "b"))
        if is_paper:
            Zb, Fs = float(model.params["Z_b"]), float(model.params["F_s"])
            Ap = np.geomspace(1.001 * Zb, box["amplitude"][1], 300)
            lp = -1.0 / eq23_printed(Ap, F_s=Fs, Z_b=Zb)
            ax.plot(lp.real, lp.imag, "r:", lw=1.5, label="-1/N, eq. 23 as printed")
            zp = complex(-1.0 / eq23_printed(pn["predicted_amplitude"], F_s=Fs, Z_b=Zb))
            ax.plot(zp.real, zp.imag, "r^", ms=7, label=f"eq. 23 at the paper's A = "
                    f"{pn['predicted_amplitude']}{xu}")
            gp = complex(G(pn["predicted_omega"]))
            ax.plot(gp.real, gp.imag, "ks", ms=6, mfc="none",
                    label=f"G_x at the paper's ω = {pn['predicted_omega']} rad/s")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.axvline(0, color="0.6", lw=0.6)
        gu = unit_ratio(u.position, u.force)
        ax.set_xlabel(label("Re G_x(jω)", gu))
        ax.set_ylabel(label("Im G_x(jω)", gu))
        ax.grid(alpha=0.3)
    if title is None:
        title = ("Nyquist plot of G_x and the -1/N loci (the paper's fig. 4, redone)"
                 if is_paper else f"Nyquist plot of G_x and -1/N: scenario {sc.name}")
    axes[0].set_title(title)
    axes[1].set_title("zoom on the origin (10x)")
    legend_below(axes[0])
    for ax, xy, texts, color in labels:
        place_labels(ax, xy, texts, fontsize=7, color=color)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_response(sim: Any, orbit: Any, path: Path, units: Any) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from lc_monitor.plotting import label

    xu = f" {units.position}" if units.position else ""
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), constrained_layout=True)
    ax = axes[0]
    ax.plot(sim.t, sim.x, lw=0.9, label="x(t), sampled lock-step simulation")
    ax.plot(sim.t, sim.reference, "k--", lw=0.6, label="setpoint")
    if orbit is not None and orbit.found:
        for y in (orbit.x_max, orbit.x_min):
            ax.axhline(y, color="r", lw=0.6, ls=":")
        ax.plot([], [], "r:", label=f"exact orbit: max / min of x (A = {orbit.amplitude:.4g}"
                f"{xu}, T = {orbit.period:.4g} s)")
    ax.set_ylabel(label("position x", units.position))
    ax.set_xlabel(label("time t", "s"))
    ax.set_title("closed-loop time response (the paper's fig. 5, redone)")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    ax = axes[1]
    if orbit is not None and orbit.found and orbit.waveform_x.size:
        ax.plot(orbit.waveform_t, orbit.waveform_x, "r-", lw=1.0,
                label="exact periodic orbit, one period from the section")
        ax.set_xlabel(label("time from the Poincaré section", "s"))
        ax.set_ylabel(label("position x", units.position))
        ax.set_title(f"one period of the exact orbit: A = {orbit.amplitude:.4g}{xu}, "
                     f"T = {orbit.period:.4g} s")
    else:
        ax.plot(sim.t, sim.v, lw=0.8, label="velocity v")
        ax.set_xlabel(label("time t", "s"))
        ax.set_ylabel(label("velocity v", units.velocity))
        ax.set_title("velocity (no periodic orbit found)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------------- html
def _f(v: Any, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float | int | np.floating):
        v = float(v)
        return "-" if not math.isfinite(v) else f"{v:.{digits}g}"
    return html.escape(str(v))


def _row(what: str, A: Any = None, omega: Any = None, note: str = "", *, ptp: Any = None,
         stable: Any = None) -> dict[str, Any]:
    period = 2 * math.pi / omega if isinstance(omega, float) and omega > 0 else None
    if ptp is None and isinstance(A, float):
        ptp = 2 * A
    return {"what": what, "amplitude": A, "peak_to_peak": ptp, "omega": omega, "period": period,
            "stable": stable, "note": note}


def _html(sc: Scenario, rows: list[dict[str, Any]], figs: list[tuple[str, str]],
          paras: list[str], notes: list[str]) -> str:
    h = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>lcsim report: {html.escape(sc.name)}</title>",
        "<style>body{font-family:sans-serif;max-width:1150px;margin:1em auto;line-height:1.4}"
        "table{border-collapse:collapse}td,th{border:1px solid #aaa;padding:3px 7px;"
        "font-size:0.9em;vertical-align:top}th{background:#eee}img{max-width:100%}"
        ".note{color:#555;font-style:italic}</style>",
        "</head>",
        "<body>",
        f"<h1>lcsim report: scenario <code>{html.escape(sc.name)}</code></h1>",
        f"<p>{html.escape(sc.friction_model)} friction {html.escape(str(dict(sc.friction_params)))}"
        f", m = {sc.mass:g}{sc.units.suffix('mass')}, PID p = {sc.gains.p:g}, "
        f"i = {sc.gains.i:g}, d = {sc.gains.d:g} "
        f"(derivative on {html.escape(sc.gains.derivative_on)}), setpoint "
        f"{sc.setpoint:g}{sc.units.suffix('position')}, "
        f"control period {sc.control_period:g} s.</p>",
        f"<p><b>Amplitude convention:</b> {html.escape(AMPLITUDE_CONVENTION)}.</p>",
        "<h2>Results side by side</h2>",
        '<table id="results">',
        f"<tr><th>source</th><th>amplitude A (half peak-to-peak) [{sc.units.position or '-'}]"
        f"</th><th>peak-to-peak [{sc.units.position or '-'}]</th><th>&omega; [rad/s]</th>"
        "<th>period [s]</th><th>stable</th>"
        "<th>note</th></tr>",
    ]
    for r in rows:
        h.append(
            f"<tr><td>{html.escape(r['what'])}</td><td>{_f(r['amplitude'])}</td>"
            f"<td>{_f(r['peak_to_peak'])}</td><td>{_f(r['omega'])}</td><td>{_f(r['period'])}</td>"
            f"<td>{_f(r['stable'])}</td><td>{html.escape(r['note'])}</td></tr>"
        )
    h.append("</table>")
    h.append("<h2>Why the numbers differ</h2>")
    h += [f"<p>{html.escape(p)}</p>" for p in paras]
    h.append("<h2>Figures</h2>")
    for src, cap in figs:
        h.append(f'<figure><img src="{html.escape(src)}" alt="{html.escape(cap)}">'
                 f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    if notes:
        h.append("<h2>Notes</h2><ul>")
        h += [f'<li class="note">{html.escape(n)}</li>' for n in notes]
        h.append("</ul>")
    h += ["</body>", "</html>", ""]
    return "\n".join(h)


# ------------------------------------------------------------------------------ explanation
def _pct(a: float, b: float, digits: int = 1) -> str:
    return f"{a / b - 1:+.{digits}%}"


def _cx(z: complex) -> str:
    return f"{z.real:.3g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.3g}j"


def explain(sc: Scenario, pred: PredictionResult, orbit: OrbitResult, ss: StickSlipResult,
            lc: Any, pc: PassivityCheck, *, continuous: tuple[float, float] | None = None
            ) -> list[str]:
    """The report's explanation, one paragraph per topic, every sentence built from the results.

    Parameters
    ----------
    sc
        The scenario.
    pred
        :func:`lc_monitor.predict.predict_scenario` of it (with eq. 23 for the paper model).
    orbit, ss, lc
        The exact orbit, the stick-slip map's result and the sampled simulation's measured cycle
        (:func:`lc_monitor.measure.measure_limit_cycle`).
    pc
        :func:`passivity` of the position DF.
    continuous
        ``(amplitude, omega)`` of a long simulation of the continuous loop, if run.

    Returns
    -------
    list of str
    """
    is_paper = sc.make_friction().kind == kernels.PAPER
    pn = PAPER_NUMBERS
    G = _gx(sc)
    paras: list[str] = []

    text = ("Amplitude convention: every amplitude in the table is half peak-to-peak of x (for "
            "the DFs, the A of x = A sin(wt)); the full swing is in the peak-to-peak column.")
    if is_paper and lc.detected:
        sim = pn["simulated_amplitude"]
        d_half, d_full = sim / lc.amplitude - 1, sim / lc.peak_to_peak - 1
        closer = "half" if abs(d_half) < abs(d_full) else "full"
        text += (f" The paper sets its simulated {sim:g} m beside its DF amplitude as the same "
                 f"quantity; our sampled simulation of its loop gives {lc.amplitude:.4g} m half "
                 f"and {lc.peak_to_peak:.4g} m full peak-to-peak, so {sim:g} is {d_half:+.1%} "
                 f"off the half and {d_full:+.1%} off the full reading: closer to the {closer} "
                 "peak-to-peak reading.")
    paras.append(text)

    if is_paper:
        p = dict(sc.friction_params)
        A_p, w_p = pn["predicted_amplitude"], pn["predicted_omega"]
        N_p = complex(eq23_printed(A_p, F_s=p["F_s"], Z_b=p["Z_b"]))
        paras.append(
            "Eqs. 19, 21 and 23 fail a dimensional check: a Fourier coefficient a1 of a force "
            "must be in N, but eq. 19 is (4 F_s/(A pi)) times a dimensionless bracket, i.e. N/m; "
            "so the imaginary part of eq. 23, a1/A, has N/m^2 while its real part b1/A = "
            "4 F_s Z_b/(pi A^2) has N/m. Besides, the in-phase and quadrature roles look "
            "swapped: 4 F_s Z_b/(pi A) (eq. 21) has the size of the dissipative (quadrature) term "
            "of a loop of width ~Z_b and height 2 F_s, while the in-phase term of a saturating "
            f"element tends to 4 F_s/pi. At the paper's A = {A_p:g} m eq. 23 gives "
            f"N = {_cx(N_p)} (N/m by its real part)."
        )
        r_p = abs(1.0 + complex(G(w_p)) * N_p)
        roots = [e for e in pred.estimates if e.method == "df-paper-eq23"]
        if roots:
            text = (f"Eq. 23 as printed, solved against this loop by lcsim predict, has "
                    f"{len(roots)} root(s): "
                    + "; ".join(f"A = {e.amplitude:.4g} m, w = {e.omega:.4g} rad/s"
                                for e in roots) + ".")
        else:
            miss = [m for m in pred.no_intersection if m.method == "df-paper-eq23"]
            text = ("Eq. 23 as printed, solved against this loop by lcsim predict, has no root in "
                    "the box" + (f" (closest |1 + G_x N| = {miss[0].closest_residual:.3g})"
                                 if miss else "") + ".")
        text += (f" At the paper's point (A = {A_p:g} m, w = {w_p:g} rad/s) |1 + G_x N| = "
                 f"{r_p:.3g}" + (", so that point is not a root of eq. 23 in this loop."
                                 if r_p > 1e-3 else ", a root."))
        paras.append(text)

    n, neg, im = pc.points, pc.negative_real_points, pc.imaginary_points
    if pc.passive_points == n:
        text = (f"Passivity: the correct DF (the table lcsim predict solves) has Im N >= 0 at all "
                f"{n} points of an (A, w) grid of the box (smallest Im N/|N| = "
                f"{pc.min_imag_ratio:.3g}), as a passive position-input element must, so -1/N "
                "lies in the closed upper half-plane: in the second quadrant where Re N > 0 "
                f"({n - neg - im} points), in the first where Re N < 0 ({neg} points), on the "
                f"imaginary axis where |Re N| <= {pc.tol:g} |N| ({im} points).")
    else:
        text = (f"Passivity: the correct DF has Im N < 0 at {n - pc.passive_points} of {n} grid "
                f"points (smallest Im N/|N| = {pc.min_imag_ratio:.3g}): the element supplies "
                "energy there.")
    wu, wr = pc.omega_upper, pc.omega_real
    text += (" G_x(jw) = jw/((i - d w^2) + j(p w - m w^3)) is in the closed upper half-plane only "
             f"for w <= sqrt(i/d) = {wu:.3g} rad/s and has Re G_x > 0 only for w < sqrt(p/m) = "
             f"{wr:.3g} rad/s")
    if wu <= wr:
        text += (", so wherever it could meet -1/N it is in the first quadrant, and a crossing "
                 f"needs Re N < 0 at some w <= {wu:.3g} rad/s.")
    else:
        text += f", so it is in the second quadrant for w in ({wr:.3g}, {wu:.3g}) rad/s."
    text += f" The signs of G_x and -1/N agree at {pc.sign_allowed_points} of the {n} grid points"
    if pc.sign_allowed_points:
        text += f", and there |1 + G_x N| >= {pc.min_residual_sign_allowed:.3g}."
    else:
        text += ", so no crossing is possible on the grid."
    if is_paper:
        w_p = pn["predicted_omega"]
        g_p = complex(G(w_p))
        n_req = -1.0 / g_p
        text += (f" At the paper's w = {w_p:g} rad/s, G_x = {_cx(g_p)}, so the loop would need "
                 f"N = -1/G_x = {_cx(n_req)} N/m")
        if n_req.imag < 0:
            text += (", whose negative imaginary part means an element that supplies energy: no "
                     "passive friction gives it.")
        elif n_req.real < 0:
            text += ", a negative in-phase stiffness."
        else:
            text += ", which a passive element with a positive in-phase stiffness could have."
    paras.append(text)

    df = [e for e in pred.estimates if e.method == "df-numerical"]
    parts = []
    if df:
        parts.append("The correct DF (lcsim predict) finds a cycle at " + "; ".join(
            f"A = {e.position_amplitude:.4g} m, w = {e.omega:.4g} rad/s ({e.input} input"
            + (f", amplitude {_pct(e.position_amplitude, orbit.amplitude)} and period "
               f"{_pct(e.period, orbit.period)} from the exact orbit" if orbit.found else "")
            + ")" for e in df) + ".")
    else:
        miss = [m for m in pred.no_intersection if m.method == "df-numerical"]
        parts.append("The correct DF (lcsim predict, "
                     + " and ".join(sorted({m.input for m in miss})) + " input) finds no cycle"
                     + (f": {miss[0].reason}." if miss else "."))
    if orbit.found:
        parts.append(
            "The exact periodic orbit (shooting on the continuous closed loop with the plant's "
            f"friction kernels) finds a cycle of amplitude {orbit.amplitude:.4g} m and period "
            f"{orbit.period:.4g} s ({'stable' if orbit.stable else 'unstable'}, Floquet max "
            f"|mu| = {orbit.max_multiplier:.3g}).")
    else:
        parts.append(f"The exact periodic orbit finds no cycle: {orbit.reason}.")
    if ss.found:
        text = ("The stick-slip event map (static F_s/F_c friction, exact linear slip phases) "
                f"finds a cycle of amplitude {ss.amplitude:.4g} m and period {ss.period:.4g} s")
        if orbit.found:
            text += (f", {_pct(ss.amplitude, orbit.amplitude)} in amplitude and "
                     f"{_pct(ss.period, orbit.period)} in period from the exact orbit; it "
                     "neglects pre-slide compliance, frictional lag and the Stribeck shape")
        parts.append(text + ".")
    else:
        parts.append(f"The stick-slip event map finds no cycle: {ss.reason}.")
    if orbit.found and ss.found and not df:
        parts.append("The loop hunts although the DF finds no cycle: the cycle is stick-slip "
                     "(stuck while the integral ramps the command up to the breakaway force, "
                     "then a slip past the setpoint), far from the sinusoid the DF assumes, and "
                     "the map, which has the stuck phase built in, finds it.")
    paras.append(" ".join(parts))

    T = sc.control_period
    if lc.detected:
        text = (f"The sampled lock-step simulation (lcsim simulate: the PID command held over "
                f"each control period T = {T:g} s) finds a cycle of amplitude {lc.amplitude:.4g} "
                f"m and period {lc.period:.4g} s")
        if orbit.found:
            text += (f", {_pct(lc.amplitude, orbit.amplitude, 2)} in amplitude and "
                     f"{_pct(lc.period, orbit.period, 2)} in period from the continuous loop's "
                     "orbit")
        if orbit.found and continuous is not None:
            text += (f"; a long simulation of the continuous loop gives amplitude "
                     f"{continuous[0]:.4g} m ({_pct(continuous[0], orbit.amplitude, 2)}), so the "
                     "difference is the sampling's")
        paras.append(text + ".")
    else:
        paras.append("The sampled lock-step simulation finds no sustained cycle "
                     f"({lc.reason or 'it settles'}).")

    if is_paper:
        ws, w_p = pn["simulated_omega"], pn["predicted_omega"]
        text = (f"The paper's simulated w = {ws:g} rad/s is pi/8 to "
                f"{abs(ws / (math.pi / 8) - 1):.1e} relative: a period of {2 * math.pi / ws:.4g} s")
        if orbit.found:
            text += (f", against the exact orbit's {orbit.period:.4g} s "
                     f"({_pct(orbit.period, 2 * math.pi / ws)})")
        text += f". Its predicted {w_p:g} rad/s (quoted as 0.35 rad/s in sec. IV)"
        text += (f" lies above sqrt(i/d) = {wu:.3g} rad/s, where G_x is in the lower half-plane "
                 "and no passive element meets it." if w_p > wu else
                 f" lies below sqrt(i/d) = {wu:.3g} rad/s.")
        paras.append(text)
    return paras


# ------------------------------------------------------------------------------------ build
def build_report(scenario: Scenario, out_dir: str | Path) -> Report:
    """Compute everything and write ``out_dir/index.html`` with PNG figures beside it.

    Parameters
    ----------
    scenario : Scenario
        A mass + PID + friction scenario.
    out_dir : str or Path
        Output folder (created if missing).

    Returns
    -------
    Report

    Raises
    ------
    ValueError
        For a textbook LTI scenario (no friction loop to audit) or an output path that is a file.
    """
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.simulate import simulate

    t0 = time.perf_counter()
    if scenario.linear_plant is not None or scenario.nonlinearity is not None:
        raise ValueError(
            f"scenario {scenario.name!r} is a textbook LTI case; the report audits mass + PID + "
            "friction loops (use lcsim predict --plot for it)"
        )
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out must be a directory, got out={str(out)!r} (a file)")
    out.mkdir(parents=True, exist_ok=True)
    sc = scenario
    model = sc.make_friction()
    is_paper = model.kind == kernels.PAPER
    notes: list[str] = []
    rows: list[dict[str, Any]] = []
    data: dict[str, Any] = {}

    # computations
    orbit = find_orbit(sc)
    data["orbit"] = orbit.to_dict()
    ss = stick_slip_cycle(sc)
    data["stick_slip"] = ss.to_dict()
    pred = predict_scenario(sc)
    data["prediction"] = pred.to_dict()
    src = next(s for s in pred.sources if s.method == "df-numerical" and s.input == "position")
    pc = passivity(sc, src)
    data["passivity"] = pc.__dict__.copy()
    sim = simulate(sc)
    lc = measure_limit_cycle(sim.t, sim.x)
    data["simulation"] = lc.to_dict()
    cont = None
    if orbit.found:
        run = simulate_continuous(sc, sc.duration, orbit.section_level)
        if run.periods.size:
            cont = (float(run.amplitudes[-1]), float(2 * math.pi / run.periods[-1]))

    # table
    pn = PAPER_NUMBERS
    paper_note = "" if is_paper else "the paper's numbers refer to its own model (paper scenario)"
    rows.append(_row("paper: DF prediction (as published)", pn["predicted_amplitude"],
                     pn["predicted_omega"], paper_note or "quoted as 0.35 rad/s in sec. IV",
                     ptp=math.nan, stable=True))
    rows.append(_row("paper: PID simulation (as published)", pn["simulated_amplitude"],
                     pn["simulated_omega"],
                     paper_note or f"{pn['simulated_omega']:g} rad/s: a "
                     f"{2 * math.pi / pn['simulated_omega']:.4g} s period",
                     ptp=math.nan))
    if is_paper:
        p = dict(sc.friction_params)
        r_p = abs(1.0 + complex(_gx(sc)(pn["predicted_omega"]))
                  * complex(eq23_printed(pn["predicted_amplitude"], F_s=p["F_s"], Z_b=p["Z_b"])))
        roots = [e for e in pred.estimates if e.method == "df-paper-eq23"]
        for e in roots:
            rows.append(_row("ours: eq. 23 as printed, this loop (lcsim predict)", e.amplitude,
                             e.omega, f"a root of 1 + G N = 0 (at the paper's point "
                             f"|1 + G N| = {r_p:.3g})", stable=e.stable))
        if not roots:
            miss = [m for m in pred.no_intersection if m.method == "df-paper-eq23"]
            rows.append(_row("ours: eq. 23 as printed, this loop (lcsim predict)", None, None,
                             f"no root ({miss[0].reason}); at the paper's point |1 + G N| = "
                             f"{r_p:.3g}"))
    else:
        notes.append("eq. 23 is the paper model's DF; not applicable to the "
                     f"{sc.friction_model} model of this scenario (row omitted)")
    for inp in ("position", "velocity"):
        label = f"ours: correct DF (numerical, {inp} input, lcsim predict)"
        found = [e for e in pred.estimates if e.method == "df-numerical" and e.input == inp]
        for e in found:
            rows.append(_row(label, e.position_amplitude, e.omega,
                             f"Loeb {'stable' if e.stable else 'unstable'}, "
                             f"{'reliable' if e.reliable else 'unreliable'} (distortion "
                             f"{e.distortion:.2g})", stable=e.stable))
        for m in (m for m in pred.no_intersection
                  if m.method == "df-numerical" and m.input == inp):
            rows.append(_row(label, None, None, f"no cycle: {m.reason}"))
    if orbit.found:
        rows.append(_row("ours: exact periodic orbit (shooting, continuous loop)",
                         orbit.amplitude, orbit.omega,
                         f"Floquet max |mu| = {orbit.max_multiplier:.3g}, residual "
                         f"{orbit.residual:.2g}", ptp=orbit.peak_to_peak, stable=orbit.stable))
    else:
        rows.append(_row("ours: exact periodic orbit", None, None, f"none: {orbit.reason}"))
    if ss.found:
        err = ""
        if orbit.found:
            err = (f"vs orbit: amplitude {_pct(ss.amplitude, orbit.amplitude)}, "
                   f"period {_pct(ss.period, orbit.period)}")
        rows.append(_row("ours: better than DF (stick-slip event map)", ss.amplitude, ss.omega,
                         err, ptp=ss.peak_to_peak, stable=ss.stable))
    else:
        rows.append(_row("ours: better than DF (stick-slip event map)", None, None,
                         f"no cycle: {ss.reason}"))
    if cont is not None:
        rows.append(_row("ours: long simulation of the same continuous loop", cont[0], cont[1],
                         f"{sc.duration:g} s from the initial state"))
    if lc.detected:
        dev = ""
        if orbit.found:
            dev = (f"vs orbit: amplitude {_pct(lc.amplitude, orbit.amplitude, 2)}, period "
                   f"{_pct(lc.period, orbit.period, 2)} (ZOH sampling at "
                   f"{sc.control_period:g} s)")
        rows.append(_row("ours: sampled lock-step simulation (lcsim simulate)", lc.amplitude,
                         lc.omega, dev, ptp=lc.peak_to_peak))
    else:
        rows.append(_row("ours: sampled lock-step simulation (lcsim simulate)", None, None,
                         f"no sustained cycle ({lc.reason or 'settles'})"))

    paras = explain(sc, pred, orbit, ss, lc, pc, continuous=cont)

    # figures
    figs: list[tuple[str, str]] = []
    scale = _preslide_scale(sc)
    if scale is not None:
        _fig_hysteresis(sc, out / "hysteresis.png", *scale)
        figs.append(("hysteresis.png", f"{sc.friction_model} model driven by x = A sin(t) for "
                     f"A above and below its pre-slide range {scale[1]} (the paper's figs. 2-3)"))
    else:
        notes.append(f"hysteresis figures omitted: the {sc.friction_model} model has no "
                     "pre-slide displacement scale")
    plot_nyquist(sc, out / "nyquist.png", orbit.omega if orbit.found else None)
    figs.append(("nyquist.png", "Nyquist plot of G_x with the -1/N loci (the paper's fig. 4)"))
    _fig_response(sim, orbit, out / "response.png", sc.units)
    figs.append(("response.png", "closed-loop response and the exact orbit (the paper's fig. 5)"))
    if not orbit.found:
        notes.append(f"no periodic orbit: {orbit.reason}")

    index = out / "index.html"
    index.write_text(_html(sc, rows, figs, paras, notes), encoding="utf-8")
    return Report(index=index, figures=[out / f for f, _ in figs], rows=rows, notes=notes,
                  paragraphs=paras, data=data, wall_time=time.perf_counter() - t0)
