"""lcsim report: a well-formed HTML file whose images exist and whose table carries the numbers
the computing modules return (the orbit's, the simulation's), for a hunting scenario and for one
where most sections do not apply; every sentence of its explanation agrees with the computed
results; the sign argument it states about G_x and a passive DF holds numerically; bad input
exits 2 with one line."""

from __future__ import annotations

import html
import math
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from lc_monitor.app import cli
from lc_monitor.app.report import Report, build_report
from lc_monitor.describing import numerical_df
from lc_monitor.loop import scenario_loops
from lc_monitor.paper_audit import PAPER_NUMBERS
from lc_monitor.scenario import load_scenario

VOID = {"meta", "img", "br", "hr", "link", "input"}


class _Checker(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = []
        self.errors: list[str] = []
        self.images: list[str] = []
        self.cells: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images.append(dict(attrs)["src"])
        if tag in ("td", "th"):
            self._cell = []
        if tag not in VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"unbalanced </{tag}> (open: {self.stack[-3:]})")
        else:
            self.stack.pop()
        if tag in ("td", "th") and self._cell is not None:
            self.cells.append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _parse(path: Path) -> _Checker:
    text = path.read_text(encoding="utf-8")
    assert text.lstrip().startswith("<!DOCTYPE html>")
    chk = _Checker()
    chk.feed(text)
    chk.close()
    assert not chk.errors, chk.errors
    assert not chk.stack, f"unclosed tags {chk.stack}"
    return chk


@pytest.fixture(scope="module")
def paper_report(tmp_path_factory) -> Report:
    return build_report(load_scenario("paper"), tmp_path_factory.mktemp("paper") / "out")


@pytest.fixture(scope="module")
def coulomb_report(tmp_path_factory) -> Report:
    return build_report(load_scenario("coulomb-pid"), tmp_path_factory.mktemp("coulomb"))


def test_report_paper(paper_report: Report) -> None:
    rep = paper_report
    chk = _parse(rep.index)
    # every figure referenced exists beside index.html and is a PNG
    assert len(chk.images) == 3
    for src in chk.images:
        f = rep.index.parent / src
        assert f.is_file() and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = rep.index.read_text()
    assert "half peak-to-peak" in text
    # the table holds the paper's numbers and our orbit's, as computed
    assert "0.0787" in chk.cells and "2.35" in chk.cells and "0.093" in chk.cells
    orb = rep.data["orbit"]
    assert orb["found"]
    assert f"{orb['amplitude']:.4g}" in chk.cells
    assert f"{orb['peak_to_peak']:.4g}" in chk.cells
    sim = rep.data["simulation"]
    assert f"{sim['amplitude']:.4g}" in chk.cells
    for label in ("eq. 23 as printed", "correct DF", "exact periodic orbit", "better than DF",
                  "sampled lock-step simulation"):
        assert any(label in c for c in chk.cells), label
    assert re.search(r"dimensional", text)


def test_report_where_sections_do_not_apply(coulomb_report: Report) -> None:
    rep = coulomb_report
    chk = _parse(rep.index)
    for src in chk.images:
        assert (rep.index.parent / src).is_file()
    assert not rep.data["orbit"]["found"]
    assert any("eq. 23" in n for n in rep.notes)
    assert any("hysteresis figures omitted" in n for n in rep.notes)
    assert not any("eq. 23 as printed" in c for c in chk.cells)


def _sig(x: float) -> str:
    return f"{x:.4g}"


def test_every_paragraph_is_printed(paper_report: Report, coulomb_report: Report) -> None:
    for rep in (paper_report, coulomb_report):
        text = rep.index.read_text(encoding="utf-8")
        assert rep.paragraphs
        for para in rep.paragraphs:
            assert f"<p>{html.escape(para)}</p>" in text


def test_coulomb_sentences_claim_no_cycle(coulomb_report: Report) -> None:
    rep = coulomb_report
    d = rep.data
    # the computed results: nothing finds a cycle for Coulomb friction
    assert not d["orbit"]["found"] and not d["stick_slip"]["found"]
    assert not d["simulation"]["detected"] and not d["prediction"]["predictions"]
    text = " ".join(rep.paragraphs)
    for claim in ("finds a cycle", "find the cycle", "predicts a cycle", "finds it",
                  "hunts"):
        assert claim not in text, claim
    # and each method says so, with its own reason
    assert "The exact periodic orbit finds no cycle: " + d["orbit"]["reason"] in text
    assert "The stick-slip event map finds no cycle: " + d["stick_slip"]["reason"] in text
    assert "position and velocity input) finds no cycle" in text
    assert "The sampled lock-step simulation finds no sustained cycle" in text
    # the passivity paragraph's counts are the computed ones
    pc = d["passivity"]
    assert f"agree at {pc['sign_allowed_points']} of the {pc['points']} grid points" in text
    assert pc["sign_allowed_points"] == 0 and "no crossing is possible on the grid" in text


def test_paper_sentences_carry_the_computed_numbers(paper_report: Report) -> None:
    rep = paper_report
    d = rep.data
    orb, ss, sim = d["orbit"], d["stick_slip"], d["simulation"]
    assert orb["found"] and ss["found"] and sim["detected"]
    text = " ".join(rep.paragraphs)
    m = re.search(r"exact periodic orbit \([^)]*\) finds a cycle of amplitude (\S+) m and period "
                  r"(\S+) s", text)
    assert m and m[1] == _sig(orb["amplitude"]) and m[2] == _sig(orb["period"])
    m = re.search(r"stick-slip event map \([^)]*\) finds a cycle of amplitude (\S+) m and period "
                  r"(\S+) s, ([+-][\d.]+)% in amplitude and ([+-][\d.]+)% in period", text)
    assert m and m[1] == _sig(ss["amplitude"]) and m[2] == _sig(ss["period"])
    assert float(m[3]) == pytest.approx(100 * (ss["amplitude"] / orb["amplitude"] - 1), abs=0.05)
    assert float(m[4]) == pytest.approx(100 * (ss["period"] / orb["period"] - 1), abs=0.05)
    m = re.search(r"simulation \([^)]*\) finds a cycle of amplitude (\S+) m and period (\S+) s, "
                  r"([+-][\d.]+)% in amplitude", text)
    assert m and m[1] == _sig(sim["amplitude"]) and m[2] == _sig(sim["period"])
    assert float(m[3]) == pytest.approx(100 * (sim["amplitude"] / orb["amplitude"] - 1),
                                       abs=0.005)
    # the DF finds no cycle exactly when predict has no numerical-DF estimate
    df = [e for e in d["prediction"]["predictions"] if e["method"] == "df-numerical"]
    assert not df and "finds no cycle" in text and "The loop hunts although the DF" in text
    # eq. 23's roots are predict's
    eq = [e for e in d["prediction"]["predictions"] if e["method"] == "df-paper-eq23"]
    m = re.search(r"has (\d+) root\(s\): A = (\S+) m, w = (\S+) rad/s", text)
    assert eq and m and int(m[1]) == len(eq)
    assert m[2] == _sig(eq[0]["amplitude"]) and m[3] == _sig(eq[0]["omega"])
    # which reading of the paper's 0.0930 is closer follows from the simulated numbers
    a = PAPER_NUMBERS["simulated_amplitude"]
    closer = ("half" if abs(a / sim["amplitude"] - 1) < abs(a / sim["peak_to_peak"] - 1)
              else "full")
    assert f"closer to the {closer} peak-to-peak reading" in text
    # the paper's simulated frequency and the period it implies
    w = PAPER_NUMBERS["simulated_omega"]
    assert f"a period of {2 * math.pi / w:.4g} s" in text
    pc = d["passivity"]
    assert f"agree at {pc['sign_allowed_points']} of the {pc['points']} grid points" in text
    assert f"|1 + G_x N| >= {pc['min_residual_sign_allowed']:.3g}" in text


@pytest.mark.parametrize("name", ["paper", "paper-lugre"])
def test_passive_df_meets_gx_only_where_the_signs_allow(name: str) -> None:
    # the claim the report and stickslip state: Im G_x >= 0 only for w <= sqrt(i/d); a passive
    # position DF has Im N >= 0, so -1/N is in the closed upper half-plane; with p/m > i/d,
    # Re G_x > 0 there, so a crossing needs Re N < 0 at w <= sqrt(i/d) (which these models do
    # have at a few points, where |1 + G N| is nevertheless far from 0)
    sc = load_scenario(name)
    g = sc.gains
    G = scenario_loops(sc, inputs=("position",))["position"]
    wu = math.sqrt(g.i / g.d)
    w = np.geomspace(0.03, 30.0, 2001)
    gx = G(w)
    far = np.abs(w / wu - 1) > 1e-6
    assert np.array_equal((gx.imag >= 0)[far], (w <= wu)[far])
    assert g.p / sc.mass > g.i / g.d and np.all(gx.real[w <= wu] > 0)
    A, W = np.meshgrid(np.geomspace(1e-4, 1.0, 30), np.geomspace(0.03, 30.0, 30))
    N = numerical_df(sc.make_friction(), A, W, rtol=1e-6).N
    assert np.all(N.imag > 0)
    Gg = G(W)
    up = W <= wu
    assert np.all(Gg.imag[~up] < 0) and np.all((-1 / N).imag[~up] > 0)
    assert np.all((-1 / N).real[up & (N.real >= 0)] <= 0) and np.all(Gg.real[up] > 0)
    need = up & (N.real < 0)
    assert need.any()
    phi = np.abs(1 + Gg * N)
    assert phi[need].min() > 0.5
    assert phi.min() > 0.2


def test_lugre_has_negative_in_phase_stiffness() -> None:
    # the example of the sign convention's docstring: -1/N in the first quadrant
    N = complex(numerical_df(load_scenario("paper-lugre").make_friction(), 4.6e-3, 30.0).N)
    assert N.real < 0 < N.imag
    z = -1 / N
    assert z.real > 0 and z.imag > 0


@pytest.mark.parametrize(
    "argv",
    [
        ["report", "--scenario", "no-such-scenario"],
        ["report", "--scenario", "paper", "--set", "friction.F_c=5"],
        ["report", "--scenario", "paper", "--set", "nonsense"],
        ["report", "--scenario", "textbook-saturation"],
    ],
)
def test_cli_bad_input_exit_2_one_line(argv, capsys, tmp_path: Path) -> None:
    assert cli.main([*argv, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lcsim report: error:")
    assert len(err.splitlines()) == 1


def test_cli_out_is_a_file(capsys, tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(["report", "--scenario", "paper", "--out", str(f)]) == 2
    assert "out" in capsys.readouterr().err
