"""DDS: ``lcsim run`` end to end, two runs at once.

canudas1995 (LuGre hunting, period ~24 s, sustained from ~68 s) and coulomb-pid (converges) run
concurrently. Each must be on its own domain and see exactly its own samples: had one monitor
received the other's ``joint_states`` (same topic, same joint name, same stamps), its sample count
would exceed the number the plant published and its detector would see time going back.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from lc_monitor.scenario import load_scenario
from lc_monitor.simulate import n_samples

pytestmark = pytest.mark.dds

RUNS = {"canudas1995": 75.0, "coulomb-pid": 40.0}


def test_two_concurrent_runs_isolated_and_monitor_verdicts(tmp_path):
    procs = {}
    for name, duration in RUNS.items():
        cmd = [sys.executable, "-m", "lc_monitor.app.cli", "run", "--scenario", name,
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
        assert r["online"]["last_stamp_ns"] == round(duration / sc.control_period) * (
            sc.control_period_ns)
        assert r["online"]["samples"] == r["samples"]  # typed like lcsim simulate's JSON
        # every node stopped by SIGINT exits cleanly (0), none needed SIGKILL
        assert all(code == 0 for code in r["exit_codes"].values()), r["exit_codes"]
    can = results["canudas1995"]["online"]
    assert can["detected"] is True, can
    # the hunting cycle of this scenario: ~24 s period, ~6 cm amplitude (in-process reference)
    assert 20.0 < can["measured_period"] < 28.0
    assert 0.03 < can["measured_amplitude"] < 0.1
    assert results["canudas1995"]["online"]["message"].startswith("limit cycle")
    coul = results["coulomb-pid"]["online"]
    assert coul["detected"] is False, coul
    assert coul["measured_amplitude"] is None  # no cycle: null, not the string "nan"
    assert results["coulomb-pid"]["online"]["message"].startswith("no limit cycle")


def _processes_mentioning(text: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().decode(errors="replace")
            with open(f"/proc/{d}/stat") as f:
                state = f.read().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmd and state != "Z":
            out.append(int(d))
    return out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_stopped_by_signal_leaves_no_processes(tmp_path, sig):
    log_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "lc_monitor.app.cli", "run", "--scenario", "paper",
           "--duration", "1000", "--no-reference", "--log-dir", str(log_dir)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        # wait until the nodes run (the params file path is on each node's command line)
        while len(_processes_mentioning(str(log_dir))) < 3 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert len(_processes_mentioning(str(log_dir))) >= 3
        time.sleep(1.0)
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err.decode()[-1000:]
    assert "interrupted" in err.decode()
    assert _processes_mentioning(str(log_dir)) == []
