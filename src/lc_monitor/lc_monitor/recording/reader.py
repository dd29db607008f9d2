"""Read rosbag2 MCAP bags (folders or single ``.mcap`` files) without a running ROS graph.

:func:`open_bag` validates the bag and returns a :class:`Bag`: its topics, its metadata records
(the scenario our recorder stores as ``lcsim_scenario``), and iterators over its messages in
log-time order, raw (:meth:`Bag.messages`) or decoded with ``mcap_ros2`` (:meth:`Bag.decoded`;
no rclpy). Everything a user can get wrong — a missing path, an empty, truncated, corrupted or
non-MCAP file, a folder without a bag, an unknown topic — raises :class:`BagError` (a
``ValueError``) with a one-line message; nothing here can hang on a bad file.

A file whose recording was killed (no summary, no footer) is refused unless ``recover=True``:
then its records are read linearly up to the last complete record — every chunk the writer had
finished.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream

from lc_monitor.recording.format import DROPS_KEY, SCENARIO_KEY, SCENARIO_METADATA
from lc_monitor.recording.format import MCAP_MAGIC as MAGIC

__all__ = ["Bag", "BagError", "BagMessage", "BagTopic", "open_bag"]

# What a damaged file can make the mcap/zstd/lz4 readers raise.
_READ_ERRORS: tuple[type[BaseException], ...] = (
    McapError, ValueError, struct.error, EOFError, OSError, KeyError, IndexError,
    UnicodeDecodeError, zlib.error, MemoryError, OverflowError, TypeError, AttributeError,
)
try:  # zstd decompression errors are their own class
    import zstandard

    _READ_ERRORS = (*_READ_ERRORS, zstandard.ZstdError)
except ImportError:  # pragma: no cover - zstandard is pinned
    pass


class BagError(ValueError):
    """A bag that cannot be read as asked: one line, naming the file and the problem."""


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag."""

    name: str
    type: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: tuple[dict[str, Any], ...] = ()
    type_description_hash: str = ""


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: serialized bytes and its times (integer ns)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass
class _File:
    path: Path
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    complete: bool = True
    recovered_bytes: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    chunks_in_time_order: bool = True  # no chunk starts before the previous one ended


class Bag:
    """An opened bag. Build it with :func:`open_bag`.

    Attributes
    ----------
    path
        What was opened (folder or file).
    files
        The ``.mcap`` files, in order.
    metadata
        ``rosbag2_bagfile_information`` from ``metadata.yaml`` (None when opened as a bare file).
    topics
        :class:`BagTopic` by name.
    truncated
        True when at least one file was incomplete and read in recovery mode.
    recording
        Our recorder's drop accounting (``metadata.yaml`` key ``lcsim_recording``:
        ``dropped_total``, ``dropped_messages`` per topic, None where not countable), or None.
    """

    def __init__(self, path: Path, files: list[_File], metadata: dict[str, Any] | None,
                 recording: dict[str, Any] | None = None) -> None:
        self.path = path
        self.recording = recording
        self._files = files
        self.files = [f.path for f in files]
        self.metadata = metadata
        self.truncated = any(not f.complete for f in files)
        topics: dict[str, BagTopic] = {}
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        qos: dict[str, tuple[dict[str, Any], ...]] = {}
        hashes: dict[str, str] = {}
        fmts: dict[str, str] = {}
        for f in files:
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                types.setdefault(ch.topic, schema.name if schema else "")
                counts[ch.topic] = counts.get(ch.topic, 0) + f.counts.get(cid, 0)
                fmts.setdefault(ch.topic, ch.message_encoding)
                hashes.setdefault(ch.topic, ch.metadata.get("topic_type_hash", ""))
                if ch.topic not in qos:
                    try:
                        q = yaml.safe_load(ch.metadata.get("offered_qos_profiles", "") or "[]")
                    except yaml.YAMLError:
                        q = []
                    qos[ch.topic] = tuple(q) if isinstance(q, list) else ()
        for name in types:
            topics[name] = BagTopic(name, types[name], counts[name], fmts[name], qos[name],
                                    hashes[name])
        self.topics = topics
        starts = [f.start_ns for f in files if f.start_ns is not None]
        ends = [f.end_ns for f in files if f.end_ns is not None]
        self.start_ns: int | None = min(starts) if starts else None
        self.end_ns: int | None = max(ends) if ends else None
        self.message_count = sum(t.message_count for t in topics.values())

    # -- metadata records ------------------------------------------------------------------------
    def metadata_records(self, name: str) -> list[dict[str, str]]:
        """The MCAP metadata records called ``name``, in file order."""
        return [dict(m.metadata) for f in self._files for m in f.metadata if m.name == name]

    @property
    def scenario_yaml(self) -> str | None:
        """The scenario text our recorder stored (``lcsim_scenario``), or None."""
        for rec in self.metadata_records(SCENARIO_METADATA):
            if SCENARIO_KEY in rec:
                return rec[SCENARIO_KEY]
        return None

    def topics_of_type(self, type_name: str) -> list[str]:
        """Names of the topics of one type (``pkg/msg/Type``), sorted."""
        return sorted(n for n, t in self.topics.items() if t.type == type_name)

    def require_topic(self, name: str) -> BagTopic:
        """The topic ``name``; :class:`BagError` listing the topics there are if it is absent."""
        if name not in self.topics:
            have = ", ".join(sorted(self.topics)) or "none"
            raise BagError(f"topic {name!r} is not in bag {self.path} (topics: {have})")
        return self.topics[name]

    # -- messages ---------------------------------------------------------------------------------
    @property
    def file_order_is_time_order(self) -> bool:
        """True when reading in file order gives log-time order up to reorderings inside a
        chunk (the recorder's arrival order): chunks do not overlap in time, files neither."""
        if not all(f.chunks_in_time_order for f in self._files):
            return False
        spans = [(f.start_ns, f.end_ns) for f in self._files
                 if f.start_ns is not None and f.end_ns is not None]
        return all(b[0] >= a[1] for a, b in pairwise(spans))

    def messages(self, topics: Iterable[str] | None = None, *,
                 file_order: bool = False) -> Iterator[BagMessage]:
        """Raw messages in log-time order (file order for a recovered file).

        Parameters
        ----------
        topics
            Only these topics (None: all).
        file_order
            Read in file order (the order the recorder received them; cheaper than the
            log-time merge).

        Yields
        ------
        BagMessage

        Raises
        ------
        BagError
            When a chunk turns out to be damaged (CRC mismatch, bad compression).
        """
        wanted = None if topics is None else set(topics)
        for f in self._files:
            yield from self._iter_file(f, wanted, file_order)

    def _iter_file(self, f: _File, wanted: set[str] | None,
                   file_order: bool = False) -> Iterator[BagMessage]:
        try:
            with open(f.path, "rb") as stream:
                if f.complete:
                    reader = SeekingReader(stream, validate_crcs=True)
                    it = reader.iter_messages(topics=None if wanted is None else sorted(wanted),
                                              log_time_order=not file_order)
                    for schema, channel, msg in it:
                        yield BagMessage(channel.topic, schema.name if schema else "",
                                         msg.log_time, msg.publish_time, msg.sequence, msg.data)
                else:
                    for msg in _recover_messages(stream, f.recovered_bytes):
                        ch = f.channels.get(msg.channel_id)
                        if ch is None or (wanted is not None and ch.topic not in wanted):
                            continue
                        schema = f.schemas.get(ch.schema_id)
                        yield BagMessage(ch.topic, schema.name if schema else "",
                                         msg.log_time, msg.publish_time, msg.sequence, msg.data)
        except BagError:
            raise
        except _READ_ERRORS as err:
            raise BagError(f"corrupted MCAP file {f.path}: {_one_line(err)}") from None

    def decoded(self, topics: Iterable[str] | None = None, *,
                file_order: bool = False) -> Iterator[tuple[BagMessage, Any]]:
        """Messages with their decoded content (``mcap_ros2`` dynamic objects, no rclpy).

        Yields
        ------
        (BagMessage, object)
            The object has the message's fields as attributes (``msg.position``,
            ``msg.header.stamp.sec``).

        Raises
        ------
        BagError
            For a damaged chunk or a payload that does not match its schema.
        """
        decoders: dict[str, Callable[[bytes], Any]] = {}
        for m in self.messages(topics, file_order=file_order):
            dec = decoders.get(m.topic)
            if dec is None:
                dec = decoders[m.topic] = self._decoder(m.topic)
            try:
                obj = dec(m.data)
            except _READ_ERRORS as err:
                raise BagError(f"cannot decode a {m.type} message on {m.topic} in {self.path}: "
                               f"{_one_line(err)}") from None
            yield m, obj

    def decoder(self, topic: str) -> Callable[[bytes], Any]:
        """A function decoding the payloads of ``topic`` (``mcap_ros2``, from its schema)."""
        return self._decoder(topic)

    def _decoder(self, topic: str) -> Callable[[bytes], Any]:
        from mcap_ros2.decoder import DecoderFactory

        for f in self._files:
            for ch in f.channels.values():
                if ch.topic == topic:
                    schema = f.schemas.get(ch.schema_id)
                    if schema is None or not schema.data:
                        break
                    try:
                        dec = DecoderFactory().decoder_for(ch.message_encoding, schema)
                    except Exception as err:  # mcap_ros2 raises its own parse errors
                        raise BagError(f"cannot parse the {schema.name} definition in "
                                       f"{self.path}: {_one_line(err)}") from None
                    if dec is None:
                        break
                    return dec
        raise BagError(f"no ros2msg schema to decode topic {topic} in {self.path}")


def _one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


class _Limited:
    """Read-only view of the first ``limit`` bytes of a stream (no copy of the file)."""

    def __init__(self, stream: IO[bytes], limit: int) -> None:
        self._s = stream
        self._left = limit

    def read(self, n: int = -1) -> bytes:
        n = self._left if n is None or n < 0 else min(n, self._left)
        data = self._s.read(n)
        self._left -= len(data)
        return data


def _recover_messages(stream: IO[bytes], limit: int) -> Iterator[Message]:
    """Messages of a truncated file, read linearly up to byte ``limit`` (found by the scan)."""
    stream.seek(0)
    view = _Limited(stream, limit)
    reader = StreamReader(view, skip_magic=False, validate_crcs=True)  # type: ignore[arg-type]
    try:
        for rec in reader.records:
            if isinstance(rec, Message):
                yield rec
    except _READ_ERRORS:
        return  # the scan already proved everything up to `limit` reads


def _scan(path: Path, recover: bool, verify: bool = True) -> _File:
    """Check one MCAP file and collect its schemas, channels, counts and metadata."""
    size = path.stat().st_size
    if size == 0:
        raise BagError(f"empty file {path} (not an MCAP bag)")
    with open(path, "rb") as stream:
        head = stream.read(len(MAGIC))
        if head != MAGIC:
            raise BagError(f"not an MCAP file: {path} (bad magic)")
        f = _File(path)
        stream.seek(max(0, size - len(MAGIC)))
        has_footer = size >= 2 * len(MAGIC) + 21 and stream.read(len(MAGIC)) == MAGIC
        summary = None
        if has_footer:
            stream.seek(0)
            try:
                reader = SeekingReader(stream, validate_crcs=True)
                summary = reader.get_summary()
                f.metadata = list(reader.iter_metadata()) if summary is not None else []
            except _READ_ERRORS as err:
                raise BagError(f"corrupted MCAP file {path}: summary unreadable "
                               f"({_one_line(err)})") from None
        if has_footer and verify:
            try:
                _verify(stream, path, summary, size)
            except BagError:
                raise
            except _READ_ERRORS as err:
                raise BagError(f"corrupted MCAP file {path}: {_one_line(err)}") from None
        if summary is not None and summary.statistics is not None:
            idx = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            f.chunks_in_time_order = all(b.message_start_time >= a.message_end_time
                                         for a, b in pairwise(idx))
            f.schemas = dict(summary.schemas)
            f.channels = dict(summary.channels)
            f.counts = dict(summary.statistics.channel_message_counts)
            if summary.statistics.message_count:
                f.start_ns = summary.statistics.message_start_time
                f.end_ns = summary.statistics.message_end_time
            return f
        if has_footer:
            # A complete file without summary/statistics (other writers): scan it linearly.
            stream.seek(0)
            _linear_scan(stream, f, path, strict=True)
            return f
        if not recover:
            raise BagError(f"truncated MCAP file {path}: no footer/summary (recording killed?); "
                           "use --recover to read it up to the last complete chunk")
        stream.seek(0)
        f.complete = False
        _linear_scan(stream, f, path, strict=False)
        if not f.channels:
            raise BagError(f"truncated MCAP file {path}: no complete chunk to recover")
        return f


def _verify(stream: IO[bytes], path: Path, summary: Any, size: int) -> None:
    """Check everything in a complete file that its checksums or its redundancy protect.

    - every chunk: decompresses to ``uncompressed_size`` bytes with ``uncompressed_crc``;
    - the data section against ``DataEnd.data_section_crc`` (when the writer computed it: it
      covers the chunk headers and message indexes, which no chunk CRC does);
    - the summary section and footer against ``Footer.summary_crc`` (the mcap library never
      checks it);
    - each chunk index of the summary against the chunk it points to (offset, length, times,
      sizes, compression) and its message index offsets against the message index records.
    """
    stream.seek(0)
    reader = StreamReader(stream, skip_magic=False, validate_crcs=True,  # type: ignore[arg-type]
                          emit_chunks=True)
    chunks: dict[int, tuple[int, Chunk]] = {}
    indexes: set[int] = set()
    footer: Footer | None = None
    data_end = data_end_start = -1  # DataEnd: its end (= the summary start) and its start
    start = len(MAGIC)
    for rec in reader.records:
        end = stream.tell()
        if isinstance(rec, Chunk):
            _, n = get_chunk_data_stream(rec, validate_crc=True)
            if n != rec.uncompressed_size:
                raise BagError(f"corrupted MCAP file {path}: chunk at byte {start} holds {n} "
                               f"bytes, its header says {rec.uncompressed_size}")
            chunks[start] = (end - start, rec)
        elif isinstance(rec, MessageIndex):
            indexes.add(start)
        elif isinstance(rec, DataEnd):
            data_end, data_end_start = end, start
        elif isinstance(rec, Footer):
            footer = rec
        start = end
    if footer is None:
        raise BagError(f"corrupted MCAP file {path}: no footer record")
    # Its opcode and length are the only bytes no CRC covers: a damaged one hides the
    # data-section CRC, or moves the records after it.
    if data_end < 0 or (footer.summary_start != 0 and data_end != footer.summary_start):
        raise BagError(f"corrupted MCAP file {path}: no data end record before the summary")
    stream.seek(data_end_start)
    # The mcap reader accepts a record shorter than its fields (length 0 here reads the same).
    if stream.read(9) != b"\x0f" + struct.pack("<Q", 4):
        raise BagError(f"corrupted MCAP file {path}: damaged data end record")
    if footer.summary_crc != 0 and footer.summary_start != 0:
        stream.seek(footer.summary_start)
        # From the summary start through the footer's summary_offset_start field.
        crc = zlib.crc32(stream.read(size - len(MAGIC) - 4 - footer.summary_start))
        if crc != footer.summary_crc:
            raise BagError(f"corrupted MCAP file {path}: summary CRC mismatch")
    if summary is None:
        return
    if len(summary.chunk_indexes) != len(chunks):
        raise BagError(f"corrupted MCAP file {path}: {len(chunks)} chunks, the summary indexes "
                       f"{len(summary.chunk_indexes)}")
    for ci in summary.chunk_indexes:
        found = chunks.get(ci.chunk_start_offset)
        if found is None:
            raise BagError(f"corrupted MCAP file {path}: no chunk at byte "
                           f"{ci.chunk_start_offset} (chunk index)")
        length, ch = found
        same = (ci.chunk_length == length and ci.message_start_time == ch.message_start_time
                and ci.message_end_time == ch.message_end_time
                and ci.compression == ch.compression and ci.compressed_size == len(ch.data)
                and ci.uncompressed_size == ch.uncompressed_size
                and all(o in indexes for o in ci.message_index_offsets.values()))
        if not same:
            raise BagError(f"corrupted MCAP file {path}: chunk at byte {ci.chunk_start_offset} "
                           "disagrees with its chunk index")


def _linear_scan(stream: IO[bytes], f: _File, path: Path, *, strict: bool) -> None:
    reader = StreamReader(stream, skip_magic=False, validate_crcs=True)  # type: ignore[arg-type]
    good = len(MAGIC)
    try:
        for rec in reader.records:
            if isinstance(rec, Schema):
                f.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                f.channels[rec.id] = rec
            elif isinstance(rec, Message):
                f.counts[rec.channel_id] = f.counts.get(rec.channel_id, 0) + 1
                f.start_ns = rec.log_time if f.start_ns is None else min(f.start_ns, rec.log_time)
                f.end_ns = rec.log_time if f.end_ns is None else max(f.end_ns, rec.log_time)
            elif isinstance(rec, Metadata):
                f.metadata.append(rec)
            elif isinstance(rec, Footer):
                break
            # Records of a chunk are yielded after the whole chunk was read and CRC-checked.
            good = stream.tell()
    except _READ_ERRORS as err:
        if strict:
            raise BagError(f"corrupted MCAP file {path}: {_one_line(err)}") from None
    # Messages of a chunk that failed half-way were counted: recount up to the last good record.
    if not strict:
        stream.seek(0)
        f.recovered_bytes = good
        f.counts.clear()
        f.start_ns = f.end_ns = None
        for m in _recover_messages(stream, good):
            f.counts[m.channel_id] = f.counts.get(m.channel_id, 0) + 1
            f.start_ns = m.log_time if f.start_ns is None else min(f.start_ns, m.log_time)
            f.end_ns = m.log_time if f.end_ns is None else max(f.end_ns, m.log_time)


def _read_metadata_yaml(path: Path) -> tuple[dict[str, Any], dict[str, Any] | None]:
    try:
        doc = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise BagError(f"unreadable {path}: {_one_line(err)}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{path} has no rosbag2_bagfile_information")
    assert isinstance(doc, dict)
    recording = doc.get(DROPS_KEY)
    if recording is not None:
        per = recording.get("dropped_messages") if isinstance(recording, dict) else None
        total = recording.get("dropped_total") if isinstance(recording, dict) else None
        late = recording.get("missed_at_start", {}) if isinstance(recording, dict) else None
        if (not isinstance(per, dict) or not _count(total) or not all(
                isinstance(k, str) and (v is None or _count(v)) for k, v in per.items())
                or not isinstance(late, dict)
                or not all(isinstance(k, str) and _count(v) for k, v in late.items())):
            raise BagError(f"{path}: {DROPS_KEY} is not a drop accounting (dropped_total, "
                           "dropped_messages)")
    storage = info.get("storage_identifier")
    if storage != "mcap":
        raise BagError(f"bag {path.parent} uses storage {storage!r}; only mcap is supported")
    files = info.get("relative_file_paths")
    if not isinstance(files, list) or not files or not all(isinstance(x, str) for x in files):
        raise BagError(f"{path} lists no relative_file_paths")
    return info, recording


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _check_counts(bag: Bag, path: Path) -> None:
    """``metadata.yaml``'s message counts must be the file's (a damaged one is refused)."""
    assert bag.metadata is not None
    total = bag.metadata.get("message_count")
    if total is not None and total != bag.message_count:
        raise BagError(f"{path} says {total} messages, the file holds {bag.message_count}")
    entries = bag.metadata.get("topics_with_message_count")
    if not isinstance(entries, list):
        raise BagError(f"{path}: topics_with_message_count is not a list")
    for e in entries:
        meta = e.get("topic_metadata") if isinstance(e, dict) else None
        name = meta.get("name") if isinstance(meta, dict) else None
        count = e.get("message_count") if isinstance(e, dict) else None
        if not isinstance(name, str) or not _count(count):
            raise BagError(f"{path}: a topics_with_message_count entry has no name/count")
        have = bag.topics[name].message_count if name in bag.topics else 0
        if have != count:
            raise BagError(f"{path} says {count} messages on {name}, the file holds {have}")


def open_bag(path: str | os.PathLike[str], *, recover: bool = False,
             verify: bool = True) -> Bag:
    """Open a rosbag2 MCAP bag folder (with ``metadata.yaml``) or a single ``.mcap`` file.

    Parameters
    ----------
    path
        Bag folder or file. A folder without ``metadata.yaml`` holding exactly one ``.mcap`` (a
        recording that did not finish) is read as that file.
    recover
        Read a truncated file (no footer) up to its last complete record instead of refusing it.
    verify
        Check every checksum and index of a complete file first (:func:`_verify`: one linear
        read); ``metadata.yaml``'s counts are always checked against the file's.

    Returns
    -------
    Bag

    Raises
    ------
    BagError
        Missing path, empty/non-MCAP/truncated/corrupted file, bad ``metadata.yaml``, a folder
        with no bag.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from lc_monitor.recording.synthetic import synthetic_bag
    >>> bag = open_bag(synthetic_bag(Path(tempfile.mkdtemp()) / "run", duration=0.01))
    >>> [m.log_time_ns for m in bag.messages(["/joint_states"])]
    [0, 5000000, 10000000]
    """
    p = Path(path)
    try:
        exists = p.exists()
    except OSError as err:   # e.g. a name too long for the file system: no such bag either
        raise BagError(f"cannot open bag {str(p)[:80]!r}"
                       f"{f' ({len(str(p))} characters)' if len(str(p)) > 80 else ''}: "
                       f"{err.strerror or err}") from None
    if not exists:
        raise BagError(f"bag {p} does not exist")
    metadata = recording = None
    if p.is_dir():
        meta_path = p / "metadata.yaml"
        if meta_path.is_file():
            metadata, recording = _read_metadata_yaml(meta_path)
            files = [p / str(rel) for rel in metadata["relative_file_paths"]]
            for fp in files:
                if not fp.is_file():
                    raise BagError(f"bag {p}: file {fp.name} listed in metadata.yaml is missing")
        else:
            files = sorted(p.glob("*.mcap"))
            if len(files) != 1:
                raise BagError(f"{p} is not a bag: no metadata.yaml and {len(files)} .mcap files")
    else:
        files = [p]
    bag = Bag(p, [_scan(fp, recover, verify) for fp in files], metadata, recording)
    if metadata is not None and not bag.truncated:
        _check_counts(bag, p / "metadata.yaml")
    return bag
