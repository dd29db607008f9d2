"""Every figure kind lcsim draws, rendered with Agg and read back as matplotlib objects.

What a reader needs from a figure, checked on each: every axes labelled on both axes with a unit
in brackets (an axes may leave its x label to the axes it shares x with, as stacked time plots
and twin axes do), a title in every figure, no two labels overlapping on the Nyquist plots (the
text boxes as drawn, from the renderer), transfer functions written as polynomials, and no
numpy RuntimeWarning while drawing (the module runs with RuntimeWarning as an error).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures saved while the test runs (savefig still writes the file)."""
    from matplotlib.figure import Figure

    figures: list[Any] = []
    original = Figure.savefig

    def savefig(self: Any, *args: Any, **kwargs: Any) -> Any:
        figures.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    return figures


def _plot_axes(fig: Any) -> list[Any]:
    """The axes that hold data (not colour bars or empty helpers)."""
    return [ax for ax in fig.axes if ax.has_data() and not hasattr(ax, "_colorbar")]


def _x_labelled(ax: Any, fig: Any) -> bool:
    if ax.get_xlabel():
        return True
    # a stacked or twin axes: its x is labelled on an axes it shares x with
    siblings = ax.get_shared_x_axes().get_siblings(ax)
    twins = [o for o in fig.axes if o is not ax and
             np.allclose(o.get_position().bounds, ax.get_position().bounds)]
    return any(o.get_xlabel() for o in [*siblings, *twins] if o is not ax)


def check_labels(fig: Any) -> None:
    """Both axes of every data axes labelled with a unit; a title in the figure."""
    axes = _plot_axes(fig)
    assert axes, "a figure without data"
    for ax in axes:
        assert _x_labelled(ax, fig), f"no x label on {ax.get_title()!r}"
        for text in (ax.get_xlabel(), ax.get_ylabel()):
            if text:
                assert UNIT.search(text), f"no unit in brackets: {text!r}"
        assert ax.get_ylabel(), f"no y label on {ax.get_title()!r}"
    titles = [ax.get_title() for ax in fig.axes] + [fig._suptitle.get_text() if fig._suptitle
                                                    else ""]
    assert any(titles), "a figure without a title"


def text_boxes(fig: Any) -> list[tuple[str, Any]]:
    """The drawn box of every text placed in the axes (annotations' text, without leader)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    if not hasattr(fig.canvas, "get_renderer"):  # closed by the code under test: a new canvas
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    out = []
    for ax in fig.axes:
        for t in ax.texts:
            if not t.get_visible() or not t.get_text():
                continue
            if hasattr(t, "update_positions"):
                t.update_positions(renderer)
            out.append((t.get_text(), Text.get_window_extent(t, renderer=renderer)))
        leg = ax.get_legend()
        if leg is not None:
            out.append(("<legend>", leg.get_window_extent(renderer=renderer)))
    return out


def assert_no_overlap(fig: Any) -> None:
    boxes = text_boxes(fig)
    for i, (ta, a) in enumerate(boxes):
        for tb, b in boxes[i + 1:]:
            assert not a.overlaps(b), f"{ta!r} overlaps {tb!r}"


# --------------------------------------------------------------------------- lcsim predict
@pytest.mark.parametrize("name", ["paper", "textbook-saturation"])
def test_predict_plot(name: str, tmp_path: Path) -> None:
    from lc_monitor.predict import plot_prediction, predict_scenario
    from lc_monitor.scenario import load_scenario

    sc = load_scenario(name)
    result = predict_scenario(sc, paper_eq23=True) if name == "paper" else predict_scenario(sc)
    fig = plot_prediction(result, str(tmp_path / "nyquist.png"))
    check_labels(fig)
    assert_no_overlap(fig)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    legend = [t.get_text() for ax in fig.axes if ax.get_legend()
              for t in ax.get_legend().get_texts()]
    # the loop as polynomials, never a coefficient list
    assert any(re.match(r"(G_[xv]|H)\(s\) = .+ / \(.*s.*\)$", t) for t in legend), legend
    assert not any("[" in t for t in legend if t.startswith(("G", "H"))), legend
    # a few amplitudes labelled, each with the unit of the loop
    amp = [t for t in texts if t.startswith("A = ")]
    assert amp, texts
    if sc.units.position:
        assert all(t.endswith(f" {sc.units.position}") for t in amp), amp
    for e in result.estimates:  # every predicted cycle is marked and named
        assert any(t.startswith(e.method) for t in texts), (e.method, texts)


# -------------------------------------------------------------------------- lcsim simulate
@pytest.mark.parametrize("name, joint", [("paper", None), ("arm", "elbow")])
def test_simulate_plot(name: str, joint: str | None, tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.measure import measure_limit_cycle
    from lc_monitor.scenario import load_scenario_file
    from lc_monitor.simulate import plot_simulation, simulate

    sc = load_scenario_file(name).joint(joint)
    res = simulate(sc, 80.0)
    lc = measure_limit_cycle(res.t, res.x, cycles=2)
    from lc_monitor.orbit import find_orbit

    orbit = find_orbit(sc, waveform_points=0) if lc.detected else None
    plot_simulation(res, str(tmp_path / "sim.png"), lc, orbit)
    (fig,) = saved
    check_labels(fig)
    labels = " ".join(ax.get_ylabel() for ax in fig.axes)
    assert f"[{sc.units.position}]" in labels and f"[{sc.units.force}]" in labels, labels
    if lc.detected:  # the measured amplitude and period are marked
        marks = [t.get_text() for ax in fig.axes for t in ax.texts] + \
            [t.get_text() for ax in fig.axes if ax.get_legend()
             for t in ax.get_legend().get_texts()]
        assert any(f"A = {lc.amplitude:.4g}" in t for t in marks), marks
        assert any(f"T = {lc.period:.4g} s" in t for t in marks), marks
        if orbit is not None and orbit.found:   # and the prediction beside it
            assert any(t.startswith("predicted (exact orbit)")
                       and f"A = {orbit.amplitude:.4g}" in t for t in marks), marks


# ---------------------------------------------------------------------------- lcsim report
def test_report_figures(tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.app.report import build_report
    from lc_monitor.scenario import load_scenario

    rep = build_report(load_scenario("paper"), tmp_path / "rep")
    assert len(saved) == len(rep.figures) >= 3
    for fig in saved:
        check_labels(fig)
    nyquist = [f for f in saved if any("Nyquist" in ax.get_title() for ax in f.axes)]
    assert nyquist
    for fig in nyquist:
        assert_no_overlap(fig)


# ---------------------------------------------------------------------- lcsim analyze --report
def test_analyze_report_figures_and_table(tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.app.bag_report import write_report
    from lc_monitor.monitor.offline import analyze_bag
    from lc_monitor.recording.synthetic import synthetic_bag

    bag = synthetic_bag(tmp_path / "bag", scenario="paper", duration=120.0)
    result = analyze_bag(bag)
    index = write_report(result, tmp_path / "rep")
    for fig in saved:
        check_labels(fig)
    titles = " ".join(ax.get_title() for f in saved for ax in f.axes)
    assert "fig. 4" not in titles  # a bag is not the paper's figure
    assert "bag" in titles
    page = index.read_text()
    # a human table: no raw keys, no None, named levels; the verdict; stick/slip statistics
    for raw in ("measured.amplitude", "predicted.df_reason", "None", "level 1"):
        assert raw not in page, raw
    assert "offline analysis equals the online monitor" in page or \
        "no online monitor statuses" in page
    if result.offline["hunting"]["verdict"] == "hunting":
        assert "stick phases per cycle" in page
    if result.effort is not None:
        assert "effort_loop.png" in page


# --------------------------------------------------------------------- lcsim identify --report
def test_identify_report_figures(tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.app.identify_report import write_identify_report
    from lc_monitor.identify import identify
    from lc_monitor.scenario import load_scenario
    from lc_monitor.simulate import simulate
    from lc_monitor.units import Units

    run = simulate(load_scenario("canudas1995"), 80.0)
    effort = np.concatenate([[0.0], run.u[:-1]])  # the command held over the step before
    ident = identify(run.t, run.x, effort, run.v, model="stribeck", bootstrap=0)
    write_identify_report({"bag": "in-process", "joint": "joint1"}, ident, tmp_path / "rep",
                          Units.of("prismatic"))
    assert len(saved) == 2
    for fig in saved:
        check_labels(fig)
    labels = [ax.get_ylabel() for f in saved for ax in f.axes]
    assert any("[m]" in t for t in labels) and any("[N]" in t for t in labels), labels


# ------------------------------------------------------------- lcsim map and lcsim continue
def test_map_heatmap(tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.sweep.grid import Grid, parse_axis
    from lc_monitor.sweep.heatmap import plot_map
    from lc_monitor.units import Units

    grid = Grid((parse_axis("pid.i=0:8:5"), parse_axis("pid.d=2:26:4")))
    status = np.zeros((5, 4), dtype=int)   # hunting everywhere ...
    status[0, :] = 1                       # ... but without integral action (settled)
    amplitude = np.where(status == 0, 0.05, np.nan)
    u = Units.of("prismatic")
    plot_map(tmp_path / "map.png", grid, status, amplitude, title="a map", unit=u.position,
             axis_units=[u.of_key(a.key) for a in grid.axes])
    (fig,) = saved
    check_labels(fig)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "pid.i [N/(m·s)]" and ax.get_ylabel() == "pid.d [N·s/m]"
    assert any("[m]" in a.get_ylabel() for a in fig.axes[1:])   # the colour bar's amplitude


def test_continuation_branch_plot(tmp_path: Path, saved: list[Any]) -> None:
    from lc_monitor.app.commands.continuation import plot_branch
    from lc_monitor.continuation import continue_orbit
    from lc_monitor.scenario import load_scenario

    sc = load_scenario("canudas1995")
    branch = continue_orbit(sc, "pid.i", 4.3, max_points=4)
    plot_branch(branch, str(tmp_path / "branch.png"), sc.units)
    (fig,) = saved
    check_labels(fig)
    assert fig.axes[0].get_xlabel() == f"pid.i [{sc.units.of_key('pid.i')}]"
