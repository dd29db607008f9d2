"""The launcher without DDS: domain leases, process-group stopping, params files, CLI errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from lc_monitor.app.launcher import DomainLease, ProcessGroup, node_sections, params_file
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
