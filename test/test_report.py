"""lcsim report: a well-formed HTML file whose images exist and whose table carries the numbers
the computing modules return (the orbit's, the simulation's), for a hunting scenario and for one
where most sections do not apply; bad input exits 2 with one line."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

from lc_monitor.app import cli
from lc_monitor.app.report import build_report, eq23_as_printed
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


def test_report_paper(tmp_path: Path) -> None:
    rep = build_report(load_scenario("paper"), tmp_path / "out")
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


def test_report_where_sections_do_not_apply(tmp_path: Path) -> None:
    rep = build_report(load_scenario("coulomb-pid"), tmp_path)
    chk = _parse(rep.index)
    for src in chk.images:
        assert (rep.index.parent / src).is_file()
    assert not rep.data["orbit"]["found"]
    assert any("eq. 23" in n for n in rep.notes)
    assert any("hysteresis figures omitted" in n for n in rep.notes)
    assert not any("eq. 23 as printed" in c for c in chk.cells)


def test_eq23_as_printed_formula() -> None:
    # the printed formula, evaluated independently here: N = a + j b X
    A, F_s, Z_b = 0.0787, 1.0, 0.001
    r = (1 - Z_b**2 / A**2) ** 0.5
    import math

    X = r - math.sqrt(32) * Z_b * math.sin(A * math.pi * r / (4 * Z_b)) / (A * math.pi)
    N = complex(eq23_as_printed(A, F_s, Z_b))
    assert N.real == pytest.approx(4 * F_s * Z_b / (A**2 * math.pi), rel=1e-12)
    assert N.imag == pytest.approx(4 * F_s / (A**2 * math.pi) * X, rel=1e-12)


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
