"""lcsim map: the grid, the physical truths a gain map must show, the cache, the CLI.

Truths (each against something the map does not compute itself):
* no hunting without integral action: with ``i = 0`` a stuck mass stays stuck, so every point
  settles, at an error the static force balance allows (``|p e| <= F_s``);
* no hunting for pure Coulomb friction (``F_s = F_c``, the ratio key at 1) under this PID, while
  the same grid with the paper's ``F_s/F_c = 1.5`` hunts;
* a hunting point's amplitude, period and max |mu| equal ``lcsim orbit`` at that point (a
  separate process, its own scenario loading from ``--set``).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from lc_monitor.app.cli import main
from lc_monitor.scenario import load_scenario
from lc_monitor.sweep.grid import Grid, parse_axis
from lc_monitor.sweep.point import STATUSES, MapSettings
from lc_monitor.sweep.runner import (
    MapPlan,
    grid_boundary,
    open_client,
    read_document,
    run_map,
    table_rows,
)

SCENARIO = "canudas1995"


def _plan(*vary: str, method: str = "orbit", overrides: tuple[str, ...] = ()) -> MapPlan:
    return MapPlan(SCENARIO, Grid(tuple(parse_axis(v) for v in vary)),
                   MapSettings(method=method), overrides)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def client():
    with open_client(None, 2) as c:
        yield c


@pytest.fixture(scope="module")
def gains_map(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("gains")
    plan = _plan("pid.i=0,4", "pid.d=4,8")
    summary = run_map(plan, out, client)
    return plan, summary, read_document(summary.document)


@pytest.fixture(scope="module")
def ratio_map(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("ratio")
    plan = _plan("friction.F_s/F_c=1,1.5", "pid.i=2,6", method="stickslip")
    summary = run_map(plan, out, client)
    return plan, summary, read_document(summary.document)


# ------------------------------------------------------------------------------------- grid
def test_axis_values_are_the_inclusive_linspace():
    ax = parse_axis("pid.i=0:12:49")
    assert len(ax.values) == 49
    assert ax.values[0] == 0.0 and ax.values[-1] == 12.0
    assert np.allclose(np.diff(ax.values), 12.0 / 48)


def test_ratio_key_sets_the_numerator_from_the_points_denominator():
    plan = _plan("friction.F_s/F_c=1.25,2", overrides=("friction.F_c=0.8",))
    pts = list(plan.points())
    for pt, q in zip(pts, (1.25, 2.0), strict=True):
        fp = pt.scenario.friction_params
        assert fp["F_c"] == 0.8
        assert fp["F_s"] == pytest.approx(q * 0.8, rel=1e-15)
    assert pts[0].key != pts[1].key


def test_cache_key_changes_with_the_scenario_and_the_method():
    a = next(_plan("pid.i=4").points()).key
    assert a == next(_plan("pid.i=4").points()).key
    assert a != next(_plan("pid.i=4", overrides=("pid.p=3.5",)).points()).key
    assert a != next(_plan("pid.i=4", method="stickslip").points()).key


@pytest.mark.parametrize("bad", ["pid.i", "pid.i=1:2", "pid.i=1:2:x", "pid.i=a,b",
                                 "pid.i=nan,1", "pid=1:2:3", "pid.i=1,1"])
def test_bad_vary_is_one_line_naming_it(bad):
    with pytest.raises(ValueError, match="--vary") as err:
        parse_axis(bad)
    assert "\n" not in str(err.value)


def test_boundary_is_the_midpoint_between_hunting_and_settled_neighbours():
    g = Grid((parse_axis("pid.i=0,1,2,3"), parse_axis("pid.d=5,7")))
    h, s, u = (STATUSES.index(k) for k in ("hunting", "settled", "undecided"))
    status = np.array([[s, s], [h, u], [h, h], [h, s]])
    got = grid_boundary(g, status)
    # along i: (0.5, 5) between i=0 and 1 at d=5, (2.5, 7) between i=2 and 3 at d=7; along d:
    # (3, 6) at i=3; the undecided (1, 7) borders nothing
    assert got == sorted([[0.5, 5.0], [2.5, 7.0], [3.0, 6.0]])


# --------------------------------------------------------------------------- physical truths
def test_no_hunting_without_integral_action(gains_map):
    _, _, doc = gains_map
    fs = load_scenario(SCENARIO).make_friction().breakaway_force
    for pt in doc["points"]:
        if pt["values"]["pid.i"] != 0.0:
            continue
        assert pt["status"] == "settled" and pt["hunting"] is False, pt
        assert pt["amplitude"] is None
        e = pt["steady_state_error"]
        # stuck for good: the proportional command is within the breakaway force
        p = load_scenario(SCENARIO).gains.p
        assert 0.0 < abs(p * e) <= fs * (1 + 1e-6), pt
        assert pt["settling_time"] is not None and pt["settling_time"] >= 0.0


def test_integral_action_hunts_at_the_papers_friction(gains_map):
    _, _, doc = gains_map
    for pt in doc["points"]:
        if pt["values"]["pid.i"] == 4.0:
            assert pt["status"] == "hunting" and pt["hunting"] is True, pt
            assert pt["amplitude"] > 0 and pt["period"] > 0
            assert 0 <= pt["max_abs_multiplier"] < 1
            assert pt["steady_state_error"] is None


def test_pure_coulomb_friction_does_not_hunt(ratio_map):
    _, summary, doc = ratio_map
    for pt in doc["points"]:
        ratio = pt["values"]["plant.friction.F_s/F_c"]
        if ratio == 1.0:
            assert pt["status"] == "settled" and pt["hunting"] is False, pt
            # integral action: what is left of the error is inside the settling band
            assert abs(pt["steady_state_error"]) <= 0.02 * 1.0 * (1 + 1e-9) + 0.01
        else:
            assert pt["status"] == "hunting", pt
    assert summary.counts == {"settled": 2, "hunting": 2}
    assert doc["boundary"] == [[1.25, 2.0], [1.25, 6.0]]


def test_coulomb_scenario_does_not_hunt_at_any_integral_gain(client, tmp_path):
    plan = MapPlan("coulomb-pid", Grid((parse_axis("pid.i=2,6"),)), MapSettings())
    doc = read_document(run_map(plan, tmp_path, client).document)
    assert [p["status"] for p in doc["points"]] == ["settled", "settled"]
    assert doc["boundary"] == []


def test_amplitude_equals_lcsim_orbit_at_the_grid_points(gains_map):
    _, _, doc = gains_map
    hunting = [pt for pt in doc["points"] if pt["hunting"]]
    assert hunting
    for pt in hunting[:2]:
        sets = [a for k, v in pt["values"].items() for a in ("--set", f"{k}={v!r}")]
        proc = subprocess.run(
            [sys.executable, "-m", "lc_monitor", "orbit", "--scenario", SCENARIO, *sets,
             "--json"], capture_output=True, text=True, timeout=300, check=True)
        orb = json.loads(proc.stdout)
        assert orb["found"]
        assert pt["amplitude"] == pytest.approx(orb["amplitude"], rel=1e-12)
        assert pt["period"] == pytest.approx(orb["period"], rel=1e-12)
        assert pt["max_abs_multiplier"] == pytest.approx(orb["max_abs_multiplier"], rel=1e-9)


# ----------------------------------------------------------------------------- table, cache
def test_table_rows_match_the_document(gains_map):
    plan, summary, doc = gains_map
    rows = table_rows(summary.table)
    assert len(rows) == plan.grid.size == len(doc["points"])
    by_index = {(int(r["i0"]), int(r["i1"])): r for r in rows}
    for pt in doc["points"]:
        row = by_index[tuple(pt["index"])]
        assert row["status"] == pt["status"]
        if pt["amplitude"] is not None:
            assert float(row["amplitude"]) == pt["amplitude"]


def test_rerun_resumes_from_the_cache(client, gains_map, tmp_path):
    import shutil

    plan, summary, doc = gains_map
    out = tmp_path / "again"
    shutil.copytree(summary.out, out)
    # an interrupted run: one result missing, one cut short mid-write
    files = sorted((out / "cache").rglob("*.json"))
    files[0].unlink()
    files[1].write_text('{"status": "hun')
    again = run_map(plan, out, client)
    assert (again.computed, again.cached) == (2, plan.grid.size - 2)
    doc2 = read_document(again.document)
    strip = ("wall_time",)
    assert ([{k: v for k, v in p.items() if k not in strip} for p in doc2["points"]]
            == [{k: v for k, v in p.items() if k not in strip} for p in doc["points"]])


def test_heatmap_png_and_overlay_hook(gains_map, tmp_path):
    from lc_monitor.sweep.heatmap import plot_map

    plan, summary, doc = gains_map
    calls = []
    png = tmp_path / "m.png"
    plot_map(png, plan.grid, summary.status, summary.amplitude, boundary=doc["boundary"],
             overlay=lambda ax: calls.append(ax))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(calls) == 1
    plot_map(tmp_path / "p.png", plan.grid, summary.status, summary.amplitude,
             overlay=[(1.0, 5.0), (2.0, 6.0)])
    assert (tmp_path / "p.png").stat().st_size > 0


# ----------------------------------------------------------------------------------- CLI
@pytest.mark.parametrize("argv, needle", [
    (["--vary", "pid.foo=1:2:2"], "pid.foo"),
    (["--vary", "pid.i=-1:2:2"], "i=-1"),
    (["--vary", "pid.i=1:2:x"], "N must be"),
    (["--vary", "pid.i=1,2", "--vary", "pid.d=1,2", "--vary", "pid.p=1,2"], "one or two"),
    (["--vary", "friction.F_s/F_x=1,2"], "F_x"),
    (["--vary", "pid.i=1,2", "--workers", "0"], "--workers"),
    (["--vary", "pid.i=1,2", "--overlay", "/nonexistent.json"], "--overlay"),
    (["--vary", "pid.i=1,2", "--scheduler", "nonsense"], "--scheduler nonsense"),
])
def test_cli_errors_exit_2_with_one_line(argv, needle, capsys, tmp_path):
    rc = main(["map", "--scenario", SCENARIO, "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("lcsim map: error:") and needle in err
    assert not (tmp_path / "o").exists()


def test_a_cycle_inside_the_settle_band_makes_a_settled_run_undecided():
    # F_s/F_c = 1.01 on canudas1995: the stick-slip map predicts a stable 1.3 mm cycle of
    # 752 s, inside the 2 cm settle band and past the orbit search's horizon; F_s = F_c has none
    from lc_monitor.stickslip import stick_slip_cycle
    from lc_monitor.sweep.point import evaluate_point

    near = load_scenario(SCENARIO, ["plant.friction.F_s=1.01"])
    ss = stick_slip_cycle(near)
    assert ss.found and ss.stable and ss.amplitude < 0.02
    res = evaluate_point(near, MapSettings(method="orbit"))
    assert res["status"] == "undecided" and res["hunting"] is None
    assert "inside the settle band" in res["reason"] and "settled" in res["reason"]
    coulomb = evaluate_point(load_scenario(SCENARIO, ["plant.friction.F_s=1.0"]),
                             MapSettings(method="orbit"))
    assert coulomb["status"] == "settled"
