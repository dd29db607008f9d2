"""``lcsim run``'s summary without DDS: the verdict, the accuracy sentences, the progress lines.

The truths are independent of the summary code: the batch detector (``measure_limit_cycle``)
for the reference as the monitor sees it, the relative errors recomputed from the numbers the
sentences quote, and the plain-text contract of a log (no carriage return, one line each).
"""

from __future__ import annotations

import io
import math
import re
from typing import Any

import pytest

from lc_monitor.app.commands import run as run_cmd
from lc_monitor.measure import measure_limit_cycle
from lc_monitor.monitor.core import NODE_DETECTOR_DEFAULTS, predict_sections
from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import simulate


@pytest.fixture(scope="module")
def paper() -> tuple[Any, Any]:
    sc = load_scenario("paper")
    return sc, simulate(sc, 120.0)


def test_reference_seen_as_the_monitor_measures_it(paper: tuple[Any, Any]) -> None:
    sc, ref = paper
    view = run_cmd._monitor_view(ref, sc.sections["monitor"]["ros__parameters"])
    truth = measure_limit_cycle(ref.t, ref.x, **NODE_DETECTOR_DEFAULTS)
    assert view["samples"] == len(ref.t)
    assert view["measured_amplitude"] == truth.amplitude
    assert view["measured_period"] == truth.period
    same, diffs = run_cmd._matches(dict(view), view)
    assert same and not diffs
    other = dict(view, measured_amplitude=view["measured_amplitude"] * (1 + 1e-6))
    same, diffs = run_cmd._matches(other, view)
    assert not same and diffs[0].startswith("amplitude")


def test_accuracy_sentences_quote_this_runs_errors(paper: tuple[Any, Any]) -> None:
    sc, ref = paper
    pred = run_cmd._in_process_prediction(sc)
    p = predict_sections({k: v["ros__parameters"] for k, v in sc.sections.items()}, sc.name)
    assert pred["predicted_amplitude"] == p.amplitude  # the monitor's own computation
    truth = measure_limit_cycle(ref.t, ref.x)
    online = {"detected": True, "measured_amplitude": truth.amplitude,
              "measured_period": truth.period, "hunting_verdict": "hunting"}
    lines = run_cmd._accuracy(pred, online, truth.to_dict(), sc, verbose=False)
    text = "\n".join(lines)
    orbit = next(ln for ln in lines if "exact orbit" in ln)
    quoted = [float(v) / 100 for v in re.findall(r"([+-]\d+\.\d)%", orbit)]
    assert quoted == pytest.approx([p.amplitude / truth.amplitude - 1,
                                    p.period / truth.period - 1], abs=6e-4)
    ss = next(ln for ln in lines if "stick-slip map" in ln)
    quoted = [float(v) / 100 for v in re.findall(r"([+-]\d+\.\d)%", ss)]
    assert quoted == pytest.approx([p.stick_slip_amplitude / p.amplitude - 1,
                                    p.stick_slip_period / p.period - 1], abs=6e-4)
    assert "describing function" in text
    # the DF's jargon only with --verbose
    assert "|1+GN|" not in text
    verbose = "\n".join(run_cmd._accuracy(pred, online, truth.to_dict(), sc, verbose=True))
    if p.df_reason:
        assert p.df_reason in verbose


def test_progress_on_a_log_is_plain_lines(monkeypatch: pytest.MonkeyPatch) -> None:
    err = io.StringIO()
    monkeypatch.setattr(run_cmd.sys, "stderr", err)
    monkeypatch.setattr(run_cmd, "PROGRESS_EVERY", 0.0)
    bar = run_cmd._Progress(200.0, tty=False)
    bar.update(50.0, 1234.0, False)
    bar.update(100.0, math.nan, True)
    bar.close()
    text = err.getvalue()
    assert "\r" not in text and "\x1b" not in text  # no spinner, no escape codes
    lines = text.splitlines()
    assert len(lines) == 2 and all(ln.startswith("lcsim run: t = ") for ln in lines)
    for line, (t, rate, cycle) in zip(lines, [(50.0, "1,234 steps/s", "no limit cycle"),
                                              (100.0, "starting", "limit cycle detected")],
                                      strict=True):
        assert f"{t:.1f} / 200.0 s simulated ({t / 200:.0%})" in line
        assert rate in line and cycle in line
