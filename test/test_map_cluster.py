"""lcsim map on a user's cluster: a Dask scheduler and two workers started as separate processes
on loopback (``dask scheduler``, ``dask worker``), and ``lcsim map --scheduler`` gives the same
table as the local cluster."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lc_monitor.sweep.runner import table_rows

DEADLINE = 60.0
VARY = ["--vary", "pid.i=0,4,8", "--vary", "pid.d=4,6"]
# what a point computes; wall_time and cached describe the run, not the result
COMPARED = ("status", "hunting", "amplitude", "period", "max_abs_multiplier",
            "steady_state_error", "settling_time", "reason", "key")


def _dask() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    if not exe.exists():
        pytest.skip("the dask command is not installed beside this python")
    return [str(exe)]


def _start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    fh = open(log, "wb")  # the child keeps its own copy of the descriptor
    try:
        return subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)  # own process group: cleaned up whole
    finally:
        fh.close()


def _wait_for(log: Path, pattern: str, proc: subprocess.Popen[bytes]) -> re.Match[str]:
    end = time.monotonic() + DEADLINE
    while time.monotonic() < end:
        m = re.search(pattern, log.read_text(errors="replace"))
        if m:
            return m
        if proc.poll() is not None:
            pytest.fail(f"{proc.args} exited {proc.returncode}: {log.read_text()[-2000:]}")
        time.sleep(0.2)
    pytest.fail(f"no {pattern!r} in {log} within {DEADLINE} s: {log.read_text()[-2000:]}")


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=20)


def _lcsim_map(out: Path, *extra: str) -> list[dict[str, str]]:
    proc = subprocess.run(
        [sys.executable, "-m", "lc_monitor", "map", "--scenario", "canudas1995", *VARY,
         "--out", str(out), "--no-plot", *extra],
        capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    rows = table_rows(out / "map.csv")
    return sorted(({k: r[k] for k in ("i0", "i1", *COMPARED)} for r in rows),
                  key=lambda r: (int(r["i0"]), int(r["i1"])))


def test_scheduler_and_two_workers_on_loopback_give_the_local_table(tmp_path):
    dask = _dask()
    procs: list[subprocess.Popen[bytes]] = []
    try:
        sched_log = tmp_path / "scheduler.log"
        procs.append(_start([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                             "--no-dashboard"], sched_log))
        address = _wait_for(sched_log, r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)",
                            procs[0]).group(1)
        for k in range(2):
            log = tmp_path / f"worker{k}.log"
            procs.append(_start([*dask, "worker", address, "--nworkers", "1", "--nthreads", "1",
                                 "--no-dashboard", "--host", "127.0.0.1"], log))
            _wait_for(log, r"Registered to:", procs[-1])
        remote = _lcsim_map(tmp_path / "remote", "--scheduler", address)
    finally:
        _stop(procs)
    local = _lcsim_map(tmp_path / "local", "--workers", "2")
    assert len(remote) == 6
    assert remote == local
    assert {r["status"] for r in local} == {"settled", "hunting"}


def test_ctrl_c_closes_the_cluster_keeps_the_table_and_a_rerun_resumes(tmp_path):
    out = tmp_path / "m"
    argv = [sys.executable, "-m", "lc_monitor", "map", "--scenario", "canudas1995",
            "--vary", "pid.i=0.5:12:40", "--method", "simulate", "--workers", "2", "--out",
            str(out), "--no-plot"]
    # SIGINT as a terminal sends it: to the whole process group (the local workers included);
    # the default disposition is restored for the child (a background job inherits SIG_IGN)
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        end = time.monotonic() + DEADLINE * 3
        table = out / "map.csv"
        while time.monotonic() < end and proc.poll() is None:
            if table.exists() and len(table.read_text().splitlines()) > 3:  # header + 2 rows
                break
            time.sleep(0.2)
        assert proc.poll() is None, "the map ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130
    assert err.strip() == "lcsim map: interrupted"
    rows = table_rows(out / "map.csv")
    cached = list((out / "cache").rglob("*.json"))
    assert 2 <= len(rows) < 40
    assert len(cached) == len(rows)  # every row written is cached, every cached one written
    again = subprocess.run([*argv, "--json"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    import json

    doc = json.loads(again.stdout)
    assert (doc["cached"], doc["computed"]) == (len(rows), 40 - len(rows))
