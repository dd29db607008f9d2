"""HTML report of a scenario: the paper audit (figures 2-5 of the paper redone, and a table of
the paper's numbers beside ours: eq. 23 as printed, the correct DF, the exact orbit, the
better-than-DF stick-slip map and the simulation).

Amplitude convention everywhere: ``amplitude`` is half peak-to-peak of the position; the full
peak-to-peak is given beside it. The figures are PNG files next to ``index.html``; matplotlib is
imported lazily. Sections that do not apply to a scenario (the paper model's hysteresis figures
and eq. 23 for other friction models, orbit rows when the loop settles) are replaced by a note.

Example
-------
>>> from lc_monitor.scenario import load_scenario
>>> rep = build_report(load_scenario("paper"), "report-paper")   # doctest: +SKIP
>>> rep.index                                                    # doctest: +SKIP
PosixPath('report-paper/index.html')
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
from lc_monitor.orbit import AMPLITUDE_CONVENTION, find_orbit, simulate_continuous
from lc_monitor.scenario import Scenario
from lc_monitor.stickslip import (
    df_check,
    loop_gx,
    position_df,
    refine_df_roots,
    stick_slip_cycle,
)

__all__ = ["PAPER_NUMBERS", "Report", "build_report", "eq23_as_printed"]

#: The paper's published numbers (section III/IV): DF prediction and PID simulation.
PAPER_NUMBERS = {
    "df": {"amplitude": 0.0787, "omega": 2.35},
    "simulation": {"amplitude": 0.0930, "omega": 0.3927},
}


def eq23_as_printed(A: Any, F_s: float, Z_b: float) -> np.ndarray:
    """The paper's eq. 23 exactly as printed (valid for ``A > Z_b``; NaN elsewhere).

    Uses :func:`lc_monitor.paper_audit.eq23_printed` when it is available.
    """
    A = np.asarray(A, dtype=np.float64)
    try:
        from lc_monitor.paper_audit import eq23_printed

        with np.errstate(all="ignore"):
            return np.asarray(eq23_printed(A, F_s=F_s, Z_b=Z_b, out_of_range="nan"))
    except (ImportError, TypeError, ValueError):
        pass
    with np.errstate(all="ignore"):
        r = np.sqrt(np.clip(1.0 - Z_b**2 / A**2, 0.0, None))
        X = r - math.sqrt(32.0) * Z_b * np.sin(A * math.pi * r / (4.0 * Z_b)) / (A * math.pi)
        N = 4 * F_s * Z_b / (A**2 * math.pi) + 1j * 4 * F_s / (A**2 * math.pi) * X
    return np.where(A > Z_b, N, np.nan + 0j)


@dataclass
class Report:
    """What :func:`build_report` wrote and computed."""

    index: Path
    figures: list[Path]
    rows: list[dict[str, Any]]
    notes: list[str]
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


def _polish_minima(phi_at: Any, A: np.ndarray, W: np.ndarray, mag: np.ndarray,
                   Z_b: float, starts: int = 8) -> list[tuple[float, float, float]]:
    """Least-squares polish from the ``starts`` smallest grid values of ``|1 + G N|`` and from a
    coarse 6 x 6 log-grid of starts over the box (the residual has narrow valleys).

    Returns ``[(A, w, |1 + G N|), ...]`` like :func:`lc_monitor.stickslip.refine_df_roots`.
    """
    from scipy.optimize import least_squares

    def resid(p: np.ndarray) -> list[float]:
        a, w = np.exp(p)
        if a <= Z_b:
            return [1e3, 1e3]
        r = complex(np.asarray(phi_at(float(a), float(w))).ravel()[0])
        return [r.real, r.imag] if np.isfinite(r) else [1e3, 1e3]

    found: list[tuple[float, float, float]] = []
    flat = np.argsort(np.nan_to_num(mag, nan=np.inf), axis=None)[:starts]
    points = [(A[ia], W[iw]) for iw, ia in (np.unravel_index(int(i), mag.shape) for i in flat)]
    points += [(a, w) for a in np.geomspace(A[0], A[-1], 6) for w in np.geomspace(W[0], W[-1], 6)]
    for a0, w0 in points:
        sol = least_squares(resid, np.log([a0, w0]), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        a, w = (float(v) for v in np.exp(sol.x))
        res = max(abs(v) for v in resid(sol.x))
        if res < 1e-9 and not any(
            abs(a / fa - 1) < 1e-6 and abs(w / fw - 1) < 1e-6 for fa, fw, _ in found
        ):
            found.append((a, w, res))
    return found


def _eq23_intersections(sc: Scenario, F_s: float, Z_b: float) -> dict[str, Any]:
    A = np.geomspace(1.001 * Z_b, 1.0, 400)
    W = np.geomspace(0.01, 50.0, 400)
    N = eq23_as_printed(A, F_s, Z_b)
    G = loop_gx(sc, W)[:, None]
    phi = 1.0 + G * N[None, :]
    mag = np.abs(phi)
    k = np.unravel_index(int(np.nanargmin(mag)), mag.shape)

    def phi_at(a: float, w: float) -> complex:
        return complex(1.0 + loop_gx(sc, w) * eq23_as_printed(a, F_s, Z_b))

    roots = refine_df_roots(phi_at, A, W, np.nan_to_num(phi, nan=1.0))
    if not roots:
        # The sign-change scan can step over a root where the printed formula turns sharply
        # (near A = 2 Z_b); polish the grid's best points by least squares before saying "none".
        roots = _polish_minima(phi_at, A, W, mag, Z_b)
    has = bool(roots)
    A_p, w_p = PAPER_NUMBERS["df"]["amplitude"], PAPER_NUMBERS["df"]["omega"]
    at_paper = complex(1.0 + loop_gx(sc, w_p) * eq23_as_printed(A_p, F_s, Z_b))
    return {
        "has_solution": has,
        "min_residual": float(mag[k]),
        "at": (roots[0][0], roots[0][1]) if roots else (float(A[k[1]]), float(W[k[0]])),
        "roots": roots,
        "residual_at_paper_point": abs(at_paper),
        "N_at_paper_A": complex(eq23_as_printed(A_p, F_s, Z_b)),
    }


# ----------------------------------------------------------------------------------- figures
def _fig_hysteresis(sc: Scenario, path: Path, scale: float, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
    for row, (fac, title) in enumerate(((3.0, f"A = 3 {label} > {label}"),
                                        (0.6, f"A = 0.6 {label} < {label}"))):
        t, x, F = _hysteresis(sc, fac * scale)
        ax = axes[row, 0]
        ax.plot(x * 1e3, F, lw=1.0)
        ax.set_xlabel("displacement x [mm]")
        ax.set_ylabel("friction F [N]")
        ax.set_title(f"{sc.friction_model} friction-displacement loop, {title}")
        ax.grid(alpha=0.3)
        ax = axes[row, 1]
        ax.plot(t, x * 1e3, lw=1.0, label="x [mm]")
        ax.plot(t, F, lw=1.0, label="F [N]")
        ax.set_xlabel("time t [s]")
        ax.set_title("input x = A sin(t) and friction vs time")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_nyquist(sc: Scenario, path: Path, orbit_omega: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2), constrained_layout=True)
    w = np.geomspace(0.02, 50.0, 1500)
    g = loop_gx(sc, w)
    model = sc.make_friction()
    A = np.geomspace(1e-5, 0.5, 60)
    wd = orbit_omega if orbit_omega else 1.0
    loc = -1.0 / position_df(model, A, wd)
    ext = 1.3 * float(np.max(np.abs(g)))
    for ax, lim, marks in ((axes[0], ext, True), (axes[1], 0.1 * ext, False)):
        ax.plot(g.real, g.imag, "k-", lw=1.5, label="G_x(jw) = X/(-F) of mass + PID")
        for wm in (0.1, 0.3, 1.0, 2.35, 5.0):
            gm = complex(loop_gx(sc, wm))
            ax.plot(gm.real, gm.imag, "k.", ms=5)
            if marks or abs(gm) < lim:
                ax.annotate(f"w={wm:g}", (gm.real, gm.imag), fontsize=7)
        ax.plot(loc.real, loc.imag, "b--", lw=1.2,
                label=f"-1/N, correct DF of the {sc.friction_model} model (w = {wd:.3g})")
        for k in range(0, A.size, 8):
            if abs(loc[k]) < lim:
                ax.annotate(f"A={A[k]:.0e}", (loc.real[k], loc.imag[k]), fontsize=6, color="b")
        if model.kind == kernels.PAPER:
            Zb, Fs = float(model.params["Z_b"]), float(model.params["F_s"])
            Ap = np.geomspace(1.001 * Zb, 0.5, 300)
            lp = -1.0 / eq23_as_printed(Ap, Fs, Zb)
            ax.plot(lp.real, lp.imag, "r:", lw=1.5, label="-1/N, eq. 23 as printed")
            pa = PAPER_NUMBERS["df"]
            zp = complex(-1.0 / eq23_as_printed(pa["amplitude"], Fs, Zb))
            ax.plot(zp.real, zp.imag, "r^", ms=7, label=f"eq. 23 at the paper's A = "
                    f"{pa['amplitude']}")
            gp = complex(loop_gx(sc, pa["omega"]))
            ax.plot(gp.real, gp.imag, "ks", ms=6, mfc="none",
                    label=f"G_x at the paper's w = {pa['omega']} rad/s")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.axvline(0, color="0.6", lw=0.6)
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
        ax.grid(alpha=0.3)
    axes[0].set_title("Nyquist plot of G_x and the -1/N loci (the paper's fig. 4, redone)")
    axes[1].set_title("zoom: -1/N stays in the 2nd quadrant; G_x never enters it")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _fig_response(sim: Any, orbit: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), constrained_layout=True)
    ax = axes[0]
    ax.plot(sim.t, sim.x, lw=0.9, label="x(t), sampled lock-step simulation")
    ax.plot(sim.t, sim.reference, "k--", lw=0.6, label="setpoint")
    if orbit is not None and orbit.found:
        for y in (orbit.x_max, orbit.x_min):
            ax.axhline(y, color="r", lw=0.6, ls=":")
        ax.plot([], [], "r:", label="exact orbit: max / min of x")
    ax.set_ylabel("position x [m]")
    ax.set_title("closed-loop time response (the paper's fig. 5, redone)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1]
    if orbit is not None and orbit.found and orbit.waveform_x.size:
        ax.plot(orbit.waveform_t, orbit.waveform_x, "r-", lw=1.0,
                label="exact periodic orbit, one period from the section")
        ax.set_xlabel("time from the Poincare section [s]")
    else:
        ax.plot(sim.t, sim.v, lw=0.8, label="velocity v [m/s]")
        ax.set_xlabel("time t [s]")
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
        f", m = {sc.mass:g} kg, PID p = {sc.gains.p:g}, i = {sc.gains.i:g}, d = {sc.gains.d:g} "
        f"(derivative on {html.escape(sc.gains.derivative_on)}), setpoint {sc.setpoint:g} m, "
        f"control period {sc.control_period:g} s.</p>",
        f"<p><b>Amplitude convention:</b> {html.escape(AMPLITUDE_CONVENTION)}.</p>",
        "<h2>Results side by side</h2>",
        '<table id="results">',
        "<tr><th>source</th><th>amplitude A (half peak-to-peak) [m]</th>"
        "<th>peak-to-peak [m]</th><th>&omega; [rad/s]</th><th>period [s]</th><th>stable</th>"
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
    paras: list[str] = []
    rows: list[dict[str, Any]] = []
    data: dict[str, Any] = {}

    # computations
    orbit = find_orbit(sc)
    data["orbit"] = orbit.to_dict()
    ss = stick_slip_cycle(sc)
    data["stick_slip"] = ss.to_dict()
    chk = df_check(sc)
    data["df_check"] = chk.__dict__.copy()
    sim = simulate(sc)
    lc = measure_limit_cycle(sim.t, sim.x)
    data["simulation"] = lc.to_dict()
    cont = None
    if orbit.found:
        run = simulate_continuous(sc, sc.duration, orbit.section_level)
        if run.periods.size:
            cont = (float(run.amplitudes[-1]), float(2 * math.pi / run.periods[-1]))
    eq23 = None
    if is_paper:
        eq23 = _eq23_intersections(sc, float(model.params["F_s"]), float(model.params["Z_b"]))
        data["eq23"] = {k: (str(v) if isinstance(v, complex) else v) for k, v in eq23.items()}

    # table
    pn = PAPER_NUMBERS
    paper_note = "" if is_paper else "the paper's numbers refer to its own model (paper scenario)"
    rows.append(_row("paper: DF prediction (as published)", pn["df"]["amplitude"],
                     pn["df"]["omega"], paper_note or "quoted as 0.35 rad/s in sec. IV",
                     ptp=math.nan, stable=True))
    rows.append(_row("paper: PID simulation (as published)", pn["simulation"]["amplitude"],
                     pn["simulation"]["omega"], paper_note or "0.3927 = pi/8: a 16 s period",
                     ptp=math.nan))
    if eq23 is not None:
        if eq23["has_solution"]:
            rows.append(_row("ours: eq. 23 as printed, this loop", eq23["at"][0], eq23["at"][1],
                             f"the printed formula's root(s) of 1 + G N = 0 (not the paper's "
                             f"point: there |1 + G N| = {eq23['residual_at_paper_point']:.3g})"))
        else:
            rows.append(_row(
                "ours: eq. 23 as printed, this loop", None, None,
                f"no intersection (min |1 + G N| = {eq23['min_residual']:.3g}); at the paper's "
                f"point |1 + G N| = {eq23['residual_at_paper_point']:.3g}, not 0",
            ))
    else:
        notes.append("eq. 23 is the paper model's DF; not applicable to the "
                     f"{sc.friction_model} model of this scenario (row omitted)")
    if chk.has_solution:
        rows.append(_row("ours: correct DF (numerical, position input)", chk.at_amplitude,
                         chk.at_omega, chk.reason))
    else:
        rows.append(_row("ours: correct DF (numerical, position input)", None, None,
                         f"{chk.reason} (min |1 + G N| = {chk.min_residual:.3g})"))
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
            err = (f"error vs orbit: amplitude {ss.amplitude / orbit.amplitude - 1:+.1%}, "
                   f"period {ss.period / orbit.period - 1:+.1%}")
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
            dev = (f"vs orbit: amplitude {lc.amplitude / orbit.amplitude - 1:+.2%}, period "
                   f"{lc.period / orbit.period - 1:+.2%} (ZOH sampling at "
                   f"{sc.control_period:g} s)")
        rows.append(_row("ours: sampled lock-step simulation (lcsim simulate)", lc.amplitude,
                         lc.omega, dev, ptp=lc.peak_to_peak))
    else:
        rows.append(_row("ours: sampled lock-step simulation (lcsim simulate)", None, None,
                         f"no sustained cycle ({lc.reason or 'settles'})"))

    # explanations
    G_p = complex(loop_gx(sc, pn["df"]["omega"]))
    N_req = -1.0 / G_p
    paras.append(
        "Amplitude convention of the paper: its numbers appear to be half peak-to-peak. The DF "
        "amplitude is by construction the A of x = A sin(wt) (half peak-to-peak), and the paper "
        "sets its simulated 0.0930 beside it as the same quantity."
        + (f" Our simulation of the paper's loop gives {lc.amplitude:.4g} m half and "
           f"{lc.peak_to_peak:.4g} m full peak-to-peak, so 0.0930 is closer to the half "
           "peak-to-peak reading." if lc.detected and is_paper else "")
    )
    paras.append(
        "Eqs. 19, 21 and 23 fail a dimensional check: a Fourier coefficient a1 of a force must be "
        "in N, but eq. 19 is (4 F_s/(A pi)) times a dimensionless bracket, i.e. N/m; so the "
        "imaginary part of eq. 23, a1/A, has N/m^2 while its real part b1/A = 4 F_s Z_b/(pi A^2) "
        "has N/m. Besides, the in-phase and quadrature roles look swapped: 4 F_s Z_b/(pi A) (eq. "
        "21) has the size of the dissipative (quadrature) term of a loop of width ~Z_b and "
        "height 2 F_s, while the in-phase term of a saturating element tends to 4 F_s/pi."
    )
    paras.append(
        "Passivity: any friction element that only dissipates has a1 >= 0, so -1/N lies in the "
        "second quadrant, and G_x(jw) = jw/((i - d w^2) + j(p w - m w^3)) enters that quadrant "
        "only if p/m < i/d, which this loop (p/m = "
        f"{sc.gains.p / sc.mass:g}, i/d = {sc.gains.i / max(sc.gains.d, 1e-300):g}) does not "
        "satisfy. At the paper's w = 2.35 rad/s the loop would need N = -1/G_x = "
        f"{N_req.real:.3g} {'+' if N_req.imag >= 0 else '-'} {abs(N_req.imag):.3g}j N/m, "
        + ("whose negative imaginary part means an element that supplies energy: no passive "
           "friction gives it." if N_req.imag < 0 else
           "whose negative real part is a negative stiffness no friction loop has.")
    )
    paras.append(
        "Why the DF fails and what works instead: hunting is stick-slip (the mass is stuck while "
        "the integral ramps the command up to the breakaway force, then slips past the setpoint "
        "and sticks again), far from a sinusoid. The exact orbit (shooting on the continuous "
        "closed loop with the same friction kernels as the plant) and the stick-slip event map "
        "(static F_s/F_c friction, exact linear slip phases) both find the cycle; the map "
        "neglects pre-slide compliance, frictional lag and the Stribeck shape, hence its "
        "remaining error."
    )
    if orbit.found and lc.detected:
        paras.append(
            "The sampled lock-step simulation holds the PID command over each control period "
            "(ZOH) and integrates the error with forward Euler, so its cycle deviates from the "
            "continuous loop's orbit by O(T); halving T halves the deviation."
        )
    if is_paper:
        paras.append(
            "The paper's simulated w = 0.3927 rad/s is exactly pi/8, a period of 16 s, "
            "apparently read off its fig. 5; its 2.35 rad/s (quoted as 0.35 rad/s in section "
            "IV) cannot come from a passive friction element in this loop (above)."
        )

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
    _fig_response(sim, orbit, out / "response.png")
    figs.append(("response.png", "closed-loop response and the exact orbit (the paper's fig. 5)"))
    if not orbit.found:
        notes.append(f"no periodic orbit: {orbit.reason}")

    index = out / "index.html"
    index.write_text(_html(sc, rows, figs, paras, notes), encoding="utf-8")
    return Report(index=index, figures=[out / f for f, _ in figs], rows=rows, notes=notes,
                  data=data, wall_time=time.perf_counter() - t0)
