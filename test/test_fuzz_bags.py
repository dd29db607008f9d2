"""Fuzz ``lcsim analyze`` with damaged bags made from one small bag of ours.

Every outcome must be a sensible result (exit 0/1 with a JSON whose sample count is what the
damaged file really holds) or exit 2 with one line; never a traceback, never a hang. The truth
for each case comes from the intact file's own layout (chunk offsets and their message counts,
read with the mcap library), not from our reader.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from lc_monitor.app.cli import main as lcsim
from lc_monitor.recording.writer import BagRecorder

N = 600  # samples: 3 s at 200 Hz
PERIOD_NS = 5_000_000
CHUNK = 2048  # bytes: ~20 chunks
CASE_TIMEOUT = 10  # s per case: a hang fails the test
JS = "sensor_msgs/msg/JointState"


class Hang(Exception):
    """A case ran past CASE_TIMEOUT."""


@contextmanager
def deadline(seconds: int) -> Iterator[None]:
    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang()

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def joint_state(k: int, names: list[str] | None = None) -> bytes:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * PERIOD_NS, 1_000_000_000)
    m.name = ["joint1"] if names is None else names
    n = len(m.name)
    m.position = [0.05 * math.sin(2 * math.pi * k / 200)] * n
    m.velocity = [0.0] * n
    m.effort = [0.0] * n
    return serialize_message(m)


def make_bag(folder: Path, *, names: list[str] | None = None, n: int = N,
             definition: str | None = None, payload: Callable[[int], bytes] | None = None,
             extra_empty: bool = False) -> Path:
    # No age limit: the layout is the same on a loaded machine.
    with BagRecorder(folder, chunk_size=CHUNK, max_chunk_age=math.inf) as rec:
        cid = rec.add_topic("/joint_states", JS, definition=definition)
        if extra_empty:
            rec.add_topic("/empty", "std_msgs/msg/Float64")
        for k in range(n):
            data = payload(k) if payload is not None else joint_state(k, names)
            rec.write(cid, data, k * PERIOD_NS, k * PERIOD_NS, k + 1)
    return folder


def layout(mcap: Path) -> dict[str, Any]:
    """The intact file's regions, from the mcap library: chunks (start, end, messages), message
    index records, data end, summary start, footer."""
    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    chunks = []
    with open(mcap, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=True)
        start = 8
        regions: dict[str, list[tuple[int, int]]] = {"MessageIndex": [], "DataEnd": [],
                                                     "Header": [], "Metadata": []}
        for rec in reader.records:
            end = f.tell()
            kind = type(rec).__name__
            if kind == "Chunk":
                from mcap.stream_reader import breakup_chunk

                msgs = sum(1 for r in breakup_chunk(rec) if type(r).__name__ == "Message")
                chunks.append((start, end, msgs))
            elif kind in regions:
                regions[kind].append((start, end))
            start = end
    size = mcap.stat().st_size
    footer_start = size - 8 - 29
    return {"chunks": chunks, "size": size, "summary_start": regions["DataEnd"][0][1],
            "footer": (footer_start, size - 8), **regions}


def region(lay: dict[str, Any], off: int) -> str:
    """The record an offset of the intact file lies in (for the failure messages)."""
    for s, e, _m in lay["chunks"]:
        if s <= off < e:
            return f"chunk@{s}+{off - s}"
    for kind in ("MessageIndex", "DataEnd", "Header", "Metadata"):
        for s, e in lay[kind]:
            if s <= off < e:
                return f"{kind}@{s}+{off - s}"
    if off < 8 or off >= lay["size"] - 8:
        return "magic"
    if off >= lay["footer"][0]:
        return "footer"
    return "summary" if off >= lay["summary_start"] else "other data record"


def run_analyze(args: list[str], capsys: Any) -> tuple[int, str, str]:
    with deadline(CASE_TIMEOUT):
        rc = lcsim(["analyze", *args, "--no-predict", "--json"])
    out, err = capsys.readouterr()
    return rc, out, err


class Tally:
    def __init__(self) -> None:
        self.tried = self.clean_errors = self.results = 0
        self.problems: list[str] = []

    def case(self, label: str, args: list[str], capsys: Any, *,
             expect_samples: int | None = None, must_fail: bool = False) -> None:
        """One case; ``expect_samples``: the result must hold exactly these samples;
        ``must_fail``: only exit 2 is acceptable (damage the format protects)."""
        self.tried += 1
        try:
            rc, out, err = run_analyze(args, capsys)
        except Hang:
            capsys.readouterr()
            self.problems.append(f"{label}: hang")
            return
        except BaseException as exc:
            capsys.readouterr()
            self.problems.append(f"{label}: traceback {type(exc).__name__}: {exc}")
            return
        if rc == 2:
            lines = err.strip().splitlines()
            if len(lines) != 1 or not lines[0].startswith("lcsim analyze: error: ") or out:
                self.problems.append(f"{label}: exit 2 but stderr {err!r}")
            else:
                self.clean_errors += 1
            if expect_samples is not None and expect_samples > 0:
                self.problems.append(f"{label}: exit 2 ({lines[-1] if lines else ''}) but "
                                     f"{expect_samples} samples are readable")
            return
        if must_fail:
            self.problems.append(f"{label}: damage not detected (exit {rc})")
            return
        try:
            d = json.loads(out)
        except ValueError:
            self.problems.append(f"{label}: exit {rc} without a JSON: {out[:80]!r}")
            return
        if rc not in (0, 1) or err.strip():
            self.problems.append(f"{label}: exit {rc}, stderr {err!r}")
            return
        if expect_samples is not None and d["samples"] != expect_samples:
            self.problems.append(f"{label}: {d['samples']} samples, expected {expect_samples}")
            return
        self.results += 1


@pytest.fixture(scope="module")
def intact(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_bag(tmp_path_factory.mktemp("fuzz") / "bag")


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _mcap(folder: Path) -> Path:
    return folder / f"{folder.name}_0.mcap"


def test_fuzz_damaged_bags(intact: Path, tmp_path: Path, capsys: Any) -> None:
    tally = Tally()
    src = _mcap(intact)
    data = src.read_bytes()
    lay = layout(src)
    chunks = lay["chunks"]
    assert len(chunks) >= 10 and sum(c[2] for c in chunks) == N

    # The intact bag: all samples, exit 0 (offline == nothing to compare, no gap, no drop).
    tally.case("intact", [str(intact)], capsys, expect_samples=N)

    # Truncations (the file alone, as a killed recorder leaves it: no metadata.yaml).
    size = lay["size"]
    cuts = sorted({*range(1, size, max(1, size // 40)), 8, 9, chunks[0][0], chunks[0][1],
                   chunks[3][1] - 1, chunks[3][1], lay["summary_start"], size - 1, size - 8})
    for i, cut in enumerate(cuts):
        f = tmp_path / f"cut{i}.mcap"
        f.write_bytes(data[:cut])
        tally.case(f"cut {cut}", [str(f)], capsys, expect_samples=0)  # refused: no footer
        complete = sum(m for (_s, e, m) in chunks if e <= cut)
        tally.case(f"cut {cut} --recover", [str(f), "--recover"], capsys,
                   expect_samples=complete)

    # Single-bit flips: across the file, and aimed at each region (chunk headers, chunk data,
    # message indexes, data end, summary, footer, magic). Our files carry chunk, data-section
    # and summary CRCs: every flip must be refused.
    targets = set(range(0, size, max(1, size // 60)))
    for s, _e, _m in chunks[:3]:
        targets |= {s, s + 1, s + 9, s + 17, s + 25, s + 33, s + 41, s + 45, s + 60}
    for kind in ("MessageIndex", "DataEnd", "Header", "Metadata"):
        for s, e in lay[kind][:2]:
            targets |= {s, s + 1, s + 9, (s + e) // 2, e - 1}
    fs, fe = lay["footer"]
    targets |= {lay["summary_start"], lay["summary_start"] + 9, fs, fs + 9, fs + 17, fs + 25,
                fe - 1, size - 1, 0, 3}
    # Every bit of the data end record's length (no CRC covers it; 4 -> 0 reads the same).
    de = lay["DataEnd"][0][0]
    flips = sorted({(off, off % 8) for off in targets} | {(de + 1, bit) for bit in range(8)})
    for off, bit in flips:
        bag = tmp_path / f"flip{off}-{bit}"
        bag.mkdir()
        b = bytearray(data)
        b[off] ^= 1 << bit
        (bag / src.name).write_bytes(b)
        shutil.copy(intact / "metadata.yaml", bag / "metadata.yaml")
        tally.case(f"flip byte {off} ({region(lay, off)}, size {size})", [str(bag)], capsys,
                   must_fail=True)

    # metadata.yaml: missing (read as the one .mcap), empty, garbage, binary, wrong counts,
    # wrong storage, a missing file, our drop accounting damaged.
    meta = (intact / "metadata.yaml").read_text()
    variants: dict[str, str | bytes | None] = {
        "missing": None, "empty": "", "garbage": "{{{: : ]", "binary": b"\xff\xfe\x00\x81",
        "list": "- 1\n- 2\n", "no_info": "foo: 1\n",
        "count": meta.replace(f"message_count: {N}", f"message_count: {N - 1}", 1),
        "storage": meta.replace("storage_identifier: mcap", "storage_identifier: sqlite3"),
        "file": meta.replace(f"- {src.name}", "- other_0.mcap", 1),
        "drops": meta.replace("dropped_total: 0", "dropped_total: lots"),
        "deep": "[" * 5000,
    }
    for label, text in variants.items():
        bag = _copy(intact, tmp_path / f"meta-{label}")
        if text is None:
            (bag / "metadata.yaml").unlink()
        elif isinstance(text, bytes):
            (bag / "metadata.yaml").write_bytes(text)
        else:
            (bag / "metadata.yaml").write_text(text)
        tally.case(f"metadata {label}", [str(bag)], capsys,
                   expect_samples=N if label == "missing" else 0)
    # A recorder that counted drops: analysed, exit 1.
    bag = _copy(intact, tmp_path / "meta-dropped")
    (bag / "metadata.yaml").write_text(meta.replace("dropped_total: 0", "dropped_total: 3"))
    rc, out, _ = run_analyze([str(bag)], capsys)
    assert rc == 1 and json.loads(out)["recording_drops"]["dropped_total"] == 3
    tally.tried += 1
    tally.results += 1

    # Foreign schemas, other payloads, empty topics, 0-joint JointStates, a gap.
    def float_payload(k: int) -> bytes:
        return serialize_message(Float64(data=float(k)))

    odd = {
        "wrong_schema_text": dict(definition="this is not a msg definition {"),
        "other_type_payload": dict(payload=float_payload),
        "zero_joints": dict(names=[]),
        "empty_topic": dict(n=0, extra_empty=True),
        "short_payload": dict(payload=lambda k: b"\x00\x01\x00\x00\x01"),
        "other_joint": dict(names=["shoulder", "joint1"]),
    }
    expect = {"wrong_schema_text": N, "other_joint": N}
    for label, kw in odd.items():
        bag = make_bag(tmp_path / f"odd-{label}", **kw)  # type: ignore[arg-type]
        tally.case(f"odd {label}", [str(bag)], capsys, expect_samples=expect.get(label, 0))
    bag = tmp_path / "odd-gap"
    with BagRecorder(bag, chunk_size=CHUNK) as rec:
        cid = rec.add_topic("/joint_states", JS)
        for k in [*range(0, 200), *range(260, N)]:
            rec.write(cid, joint_state(k), k * PERIOD_NS)
    rc, out, _ = run_analyze([str(bag)], capsys)
    d = json.loads(out)
    assert rc == 1 and d["gaps"] == 1 and d["longest_gap_s"] == pytest.approx(61 * 0.005)
    tally.tried += 1
    tally.results += 1

    print(f"\nfuzz: tried {tally.tried}, clean errors {tally.clean_errors}, sensible results "
          f"{tally.results}, problems {len(tally.problems)}")
    assert tally.tried >= 100
    assert not tally.problems, "\n".join(tally.problems[:30])
    assert tally.clean_errors + tally.results == tally.tried
