"""lcsim map --boundary continuation: the hunting boundary located between grid points.

Truths, each from a method the refinement does not use:
* the segments are exactly the neighbour pairs (one hunting, the other settled or diverged) that
  a brute-force scan of a random status array finds;
* at a located fold the orbit ends: just inside it ``find_orbit`` (Newton on the return map,
  no continuation) finds a stable orbit, just outside it a forward run from near the setpoint
  diverges;
* a fold past a diverged neighbour means a stable cycle coexists there with the diverging run
  from rest: ``find_orbit`` seeded by a run from 1 cm below the setpoint finds it stable at the
  neighbour, while the map's own run from rest diverged.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lc_monitor.app.cli import main
from lc_monitor.orbit import ClosedLoop, find_orbit
from lc_monitor.scenario import load_scenario
from lc_monitor.sweep.boundary import BOUNDARY_KINDS, boundary_segments, refine_segment
from lc_monitor.sweep.grid import Grid, parse_axis
from lc_monitor.sweep.point import STATUSES
from lc_monitor.sweep.runner import MapPlan, MapSettings, open_client, read_document, run_map


def test_segments_are_the_hunting_neighbour_pairs_of_a_brute_force_scan():
    rng = np.random.default_rng(7)
    grid = Grid((parse_axis("pid.i=0:1:6"), parse_axis("pid.d=0:1:5")))
    codes = [*range(len(STATUSES)), -1]
    status = rng.choice(codes, size=grid.shape).astype(np.int8)
    hunt = STATUSES.index("hunting")
    other = {STATUSES.index("settled"), STATUSES.index("diverged")}
    expected = set()
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                a, b = i + di, j + dj
                if 0 <= a < grid.shape[0] and 0 <= b < grid.shape[1] \
                        and status[i, j] == hunt and status[a, b] in other:
                    expected.add(((i, j), (a, b)))
    segs = boundary_segments(grid, status)
    assert {(s.inside, s.outside) for s in segs} == expected
    assert len(segs) == len(expected) > 0
    for s in segs:
        moved = [k for k in range(2) if s.inside[k] != s.outside[k]]
        assert moved == [s.axis]
        assert s.outside_status == STATUSES[status[s.outside]]


@pytest.fixture(scope="module")
def client():
    with open_client(None, 2) as c:
        yield c


def _diverges(name: str, sets: list[str], t_max: float = 2000.0) -> bool:
    """A forward run of the continuous loop from 1 cm below the setpoint leaves 5 m."""
    loop = ClosedLoop(load_scenario(name, [*sets, "plant.x0=0.99"]))
    st = loop.initial_state()
    while st.t < t_max:
        r = loop.run(st, 50.0)
        if not math.isfinite(r["xmax"]) or max(abs(r["xmax"]), abs(r["xmin"])) > 5.0:
            return True
    return False


def test_a_located_fold_is_where_the_orbit_ends(client, tmp_path):
    # paper-lugre in d at i = 4: the grid sees hunting at 0.4, divergence at 0.1
    plan = MapPlan("paper-lugre", Grid((parse_axis("pid.d=0.1,0.4"),)), MapSettings())
    summary = run_map(plan, tmp_path, client, refine_boundary=True)
    assert [STATUSES[c] for c in summary.status] == ["diverged", "hunting"]
    (item,) = read_document(summary.document)["continuation_boundary"]
    assert item["kind"] == "fold" and item["axis"] == "pid.d"
    fold = item["value"]
    assert 0.1 < fold < 0.4 and item["point"] == [fold] and not item["past_neighbour"]
    # (from 1 cm below the setpoint: near the fold the run from rest leaves the cycle's basin)
    inside = load_scenario("paper-lugre", [f"pid.d={fold + 0.02!r}", "plant.x0=0.99"])
    orb = find_orbit(inside, tol=1e-9, waveform_points=0, seed="simulation")
    assert orb.found and orb.stable, orb.reason
    assert _diverges("paper-lugre", [f"pid.d={fold - 0.02!r}"])
    # a rerun takes the segment from the cache, unchanged
    again = run_map(plan, tmp_path, client, refine_boundary=True)
    (cached,) = again.refined
    assert cached["cached"] and cached["value"] == fold


def test_a_fold_past_a_diverged_neighbour_is_a_coexisting_cycle(client, tmp_path):
    # the orbit is followed past the diverged neighbour, up to the next diverged point
    plan = MapPlan("canudas1995", Grid((parse_axis("pid.i=19,21,23"),)), MapSettings())
    summary = run_map(plan, tmp_path, client, refine_boundary=True)
    assert [STATUSES[c] for c in summary.status] == ["hunting", "diverged", "diverged"]
    (item,) = summary.refined
    assert item["kind"] == "fold" and item["past_neighbour"] and 21.0 < item["value"] < 23.0
    # with the neighbour at the grid's end the orbit is followed to it, and persists there
    short = MapPlan("canudas1995", Grid((parse_axis("pid.i=19,21"),)), MapSettings())
    (end,) = run_map(short, tmp_path / "short", client, refine_boundary=True).refined
    assert end["kind"] == "persists" and end["value"] is None
    assert end["reached"] == pytest.approx(21.0)
    # the cycle the run from rest missed at i = 21: found from near the setpoint, stable
    near = load_scenario("canudas1995", ["pid.i=21", "plant.x0=0.99"])
    orb = find_orbit(near, tol=1e-9, waveform_points=0, seed="simulation")
    assert orb.found and orb.stable, orb.reason


def test_refine_segment_reports_a_period_growing_without_bound_not_a_fold():
    # towards i = 0 the hunting period grows like 1/i (canudas1995: 80 s at i = 1)
    sc = load_scenario("canudas1995", ["pid.i=2"])
    res = refine_segment(sc, "pid.i", 2.0, 0.0)
    assert res["kind"] in ("period_diverges", "unresolved") and res["value"] is None
    assert 0.0 < res["reached"] < 2.0
    if res["kind"] == "period_diverges":
        assert res["period"] > 2.9 * find_orbit(sc, waveform_points=0).period


def test_cli_prints_the_segments_and_writes_them_to_the_document(tmp_path, capsys):
    out = tmp_path / "m"
    rc = main(["map", "--scenario", "paper-lugre", "--vary", "pid.d=0.1,0.4", "--workers", "1",
               "--boundary", "continuation", "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "boundary by continuation (1 segments: fold 1)" in text
    doc = json.loads((out / "map.json").read_text())
    (item,) = doc["continuation_boundary"]
    assert f"towards pid.d=0.1 (diverged): fold at pid.d={item['value']:.6g}" in text
    assert set(item) >= {"axis", "from", "to", "outside_status", "kind", "value", "point",
                         "description", "past_neighbour", "reached"}
    assert item["kind"] in BOUNDARY_KINDS
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
