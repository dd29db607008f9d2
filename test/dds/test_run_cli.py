"""DDS: ``lcsim run`` end to end, two runs at once.

canudas1995 (LuGre hunting, period ~24 s, sustained from ~68 s) and coulomb-pid (converges) run
concurrently. Each must be on its own domain and see exactly its own samples: had one monitor
received the other's ``joint_states`` (same topic, same joint name, same stamps), its sample count
would exceed the number the plant published and its detector would see time going back.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import n_samples

pytestmark = pytest.mark.dds

RUNS = {"canudas1995": 75.0, "coulomb-pid": 40.0}


def test_two_concurrent_runs_isolated_and_monitor_verdicts(tmp_path):
    procs = {}
    for name, duration in RUNS.items():
        cmd = [sys.executable, "-m", "lc_monitor.cli", "run", "--scenario", name,
               "--duration", str(duration), "--json", "--no-reference",
               "--prediction-wait", "0", "--log-dir", str(tmp_path / name)]
        procs[name] = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       env=dict(os.environ), start_new_session=True)
    results = {}
    try:
        for name, p in procs.items():
            out, err = p.communicate(timeout=240)
            assert p.returncode == 0, f"{name}: rc={p.returncode}\n{err.decode()[-2000:]}"
            results[name] = json.loads(out)
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, 2)
                p.wait(timeout=30)
    assert results["canudas1995"]["domain_id"] != results["coulomb-pid"]["domain_id"]
    for name, duration in RUNS.items():
        r = results[name]
        sc = load_scenario(name)
        assert r["samples"] == n_samples(duration, sc.control_period), name
        assert int(r["online"]["last_stamp_ns"]) == round(duration / sc.control_period) * (
            sc.control_period_ns)
        # every node stopped by SIGINT exits cleanly (0), none needed SIGKILL
        assert all(code == 0 for code in r["exit_codes"].values()), r["exit_codes"]
    can = results["canudas1995"]["online"]
    assert can["detected"] == "true", can
    # the hunting cycle of this scenario: ~24 s period, ~6 cm amplitude (in-process reference)
    assert 20.0 < float(can["measured_period"]) < 28.0
    assert 0.03 < float(can["measured_amplitude"]) < 0.1
    assert results["canudas1995"]["online"]["message"].startswith("limit cycle")
    coul = results["coulomb-pid"]["online"]
    assert coul["detected"] == "false", coul
    assert results["coulomb-pid"]["online"]["message"].startswith("no limit cycle")
