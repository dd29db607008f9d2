"""The launcher without DDS: domain leases, process-group stopping, params files, CLI errors."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import pytest
import yaml

from lc_monitor.app.launcher import (
    DIE_WITH_PARENT_SHIM,
    DomainLease,
    ProcessGroup,
    node_sections,
    params_file,
)
from lc_monitor.scenario import load_scenario


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("LCSIM_DOMAIN_LOCK_DIR", str(tmp_path / "locks"))
    return tmp_path / "locks"


def test_leases_are_exclusive_and_released(lock_dir):
    a = DomainLease(seed=1)
    b = DomainLease(seed=1)  # same preferred order: must skip a's id
    assert a.domain_id != b.domain_id
    with pytest.raises(RuntimeError, match=str(a.domain_id)):
        DomainLease(a.domain_id)
    a.release()
    c = DomainLease(a.domain_id)  # free again
    assert c.domain_id == a.domain_id
    b.release()
    c.release()


def test_lease_held_by_another_process_is_respected(lock_dir):
    code = ("import sys, time; from lc_monitor.app.launcher import DomainLease; "
            "l = DomainLease(7); print('held', flush=True); time.sleep(30)")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         env=dict(os.environ), start_new_session=True)
    try:
        assert p.stdout.readline().strip() == b"held"
        with pytest.raises(RuntimeError):
            DomainLease(7)
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    DomainLease(7).release()  # the lock died with its holder


@pytest.mark.parametrize("bad", [-1, 233, 1.5, True])
def test_bad_domain_id_is_a_value_error(lock_dir, bad):
    with pytest.raises(ValueError, match="domain_id"):
        DomainLease(bad)


def test_stop_escalates_and_leaves_no_orphans(tmp_path):
    # A leader that ignores SIGINT and SIGTERM, with a child of its own in its group.
    code = ("import signal, subprocess, sys, time\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "c = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
            "print(c.pid, flush=True)\n"
            "time.sleep(60)\n")
    group = ProcessGroup(42, log_dir=tmp_path)
    proc = group.start_python("stubborn", ["-c", code])
    deadline = time.monotonic() + 20
    while not proc.log_path.read_text().strip() and time.monotonic() < deadline:
        time.sleep(0.05)
    child = int(proc.log_path.read_text().split()[0])
    codes = group.stop(grace=0.5)
    assert codes["stubborn"] == -signal.SIGKILL
    time.sleep(0.2)
    assert proc.popen.returncode is not None  # the leader was reaped by us
    # the grandchild was killed with the group (it may linger as a zombie of init, never alive)
    try:
        state = open(f"/proc/{child}/stat").read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        state = "gone"
    assert state in ("gone", "Z"), state


def test_sigint_stops_a_well_behaved_child_cleanly(tmp_path):
    group = ProcessGroup(42, log_dir=tmp_path)
    # (its own SIGINT handler: a child of a shell's background job starts with SIGINT ignored)
    group.start_python("sleeper", ["-c", "import signal, time\n"
                                   "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
                                   "try:\n print('ready', flush=True)\n"
                                   " time.sleep(60)\nexcept KeyboardInterrupt:\n pass\n"])
    # signal it only once it handles SIGINT (interpreter start-up is slow on a loaded machine)
    log = tmp_path / "sleeper.log"
    deadline = time.monotonic() + 60.0
    while not (log.exists() and "ready" in log.read_text()):
        assert time.monotonic() < deadline, "sleeper never started"
        time.sleep(0.05)
    assert group.stop(grace=30.0) == {"sleeper": 0}


def _state(pid: int) -> str:
    """A process's state letter ("Z": a zombie), "gone" once it is reaped."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return "gone"


def _wait_dead(pid: int, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while _state(pid) not in ("gone", "Z") and time.monotonic() < deadline:
        time.sleep(0.01)
    return _state(pid)


def _launcher_with_child(child_code: str, lease_id: int | None = None) -> tuple[Any, int]:
    """A launcher process (its own session) that starts ``child_code`` through a ProcessGroup
    and then sleeps; it and the child's pid once the child said "ready"."""
    lease = f"DomainLease({lease_id})" if lease_id is not None else "None"
    code = ("import time\n"
            "from lc_monitor.app.launcher import DomainLease, ProcessGroup\n"
            f"lease = {lease}\n"
            f"g = ProcessGroup(lease.domain_id if lease else 42, lease=lease)\n"
            f"p = g.start_python('child', ['-c', {child_code!r}])\n"
            "print(p.pid, flush=True)\n"
            "time.sleep(600)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              start_new_session=True)
    assert parent.stdout is not None
    line = parent.stdout.readline()  # the child's pid, then its "ready" (shared stdout)
    assert line.strip().isdigit(), line
    assert parent.stdout.readline().strip() == b"ready"
    return parent, int(line)


def _kill_both(parent: subprocess.Popen[bytes], child: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(child, signal.SIGKILL)
    if parent.poll() is None:
        os.killpg(parent.pid, signal.SIGKILL)
        parent.wait()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_child_dies_with_its_killed_launcher():
    # The launcher is SIGKILLed: no stop(), no cleanup; the kernel must end the child.
    parent, child = _launcher_with_child(
        "import time; print('ready', flush=True); time.sleep(600)")
    try:
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        assert _wait_dead(child, 60.0) in ("gone", "Z")  # a zombie of init: never reaped here
    finally:
        _kill_both(parent, child)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_the_shim_runs_nothing_once_its_launcher_is_gone(tmp_path):
    # The shim's race check: a parent pid other than its own parent's is a launcher that died
    # (the child was reparented) before the death signal was asked for.
    marker = tmp_path / "ran"
    command = [sys.executable, "-c", f"open({str(marker)!r}, 'w').close()"]
    shim = [sys.executable, "-I", "-S", "-c", DIE_WITH_PARENT_SHIM]
    gone = subprocess.run([*shim, str(os.getpid() + 1), *command], timeout=60)
    assert gone.returncode == 1 and not marker.exists()
    alive = subprocess.run([*shim, str(os.getpid()), *command], timeout=60)
    assert alive.returncode == 0 and marker.exists()  # the same command with us as the parent


def test_a_child_started_from_a_thread_outlives_the_thread(tmp_path):
    # The death signal follows the thread that forked: from a short-lived thread it would stop
    # the child when the thread ends, so there the group does not ask for it.
    group = ProcessGroup(42, log_dir=tmp_path)
    started: list[Any] = []
    code = ("import signal, sys, time\n"
            "signal.signal(signal.SIGUSR1, lambda *a: sys.exit(0))\n"
            "print('ready', flush=True)\ntime.sleep(600)\n")
    log = tmp_path / "child.log"

    def start_and_wait() -> None:
        # the thread ends only once the child runs its own code: any death signal is set then
        started.append(group.start_python("child", ["-c", code]))
        deadline = time.monotonic() + 60.0
        while "ready" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)

    thread = threading.Thread(target=start_and_wait)
    try:
        thread.start()
        thread.join()
        assert "ready" in log.read_text(), "child never ready"
        deadline = time.monotonic() + 60.0
        while os.path.exists(f"/proc/self/task/{thread.native_id}"):  # its exit is complete
            assert time.monotonic() < deadline, "thread still there"
            time.sleep(0.05)
        os.kill(started[0].pid, signal.SIGUSR1)
        assert started[0].popen.wait(timeout=60) == 0  # alive until asked: not SIGTERMed
    finally:
        group.stop(grace=1.0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_launchers_children_keep_its_domain_lease(lock_dir):
    # A child that survives its launcher (here: it ignores SIGTERM) still holds the lease.
    parent, child = _launcher_with_child(
        "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
        "print('ready', flush=True); time.sleep(600)", lease_id=9)
    try:
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        with pytest.raises(RuntimeError, match="9"):
            DomainLease(9)
        assert _state(child) not in ("gone", "Z")
        os.killpg(child, signal.SIGKILL)
        assert _wait_dead(child, 60.0) in ("gone", "Z")
        DomainLease(9).release()  # the lock died with its last holder
    finally:
        _kill_both(parent, child)


def test_params_file_round_trips_node_sections(tmp_path):
    sc = load_scenario("paper")
    sections = node_sections(sc.sections, duration=12.5, subscribers=3)
    path = params_file(sections, tmp_path / "p.yaml")
    doc = yaml.safe_load(path.read_text())
    plant = doc["/**/plant"]["ros__parameters"]
    assert plant["end_time"] == 12.5 and plant["wait_for_subscribers"] == 3
    assert plant["clock_mode"] == "lockstep" and plant["friction"]["model"] == "paper"
    assert doc["/**/pid"]["ros__parameters"]["use_sim_time"] is True
    assert doc["/**/pid"]["ros__parameters"]["p"] == sc.gains.p
    with pytest.raises(ValueError, match="duration"):
        node_sections(sc.sections, duration=-1.0)


def test_lcsim_run_user_errors_exit_2_with_one_line():
    for argv in (["--scenario", "no-such-scenario"], ["--scenario", "paper", "--set", "pid.p=-1"]):
        p = subprocess.run([sys.executable, "-m", "lc_monitor.app.cli", "run", *argv],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1 and "lcsim run: error:" in p.stderr
