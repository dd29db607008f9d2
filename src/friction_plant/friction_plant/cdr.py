"""Serialised ``sensor_msgs/msg/JointState`` in and pre-serialised messages out (no rclpy import).

rclpy converts a message object to C and back on every publish and take (~10-20 us each in
Python). The lock-step hot path instead decodes the JointState fields it needs with ``struct``
(:class:`JointStateDecoder`, one decoder with one result shape, also used to read bags) and
publishes bytes packed into a template that rclpy itself serialised once (:class:`CdrTemplate`).
What goes on the wire is the standard CDR any subscriber reads.

``friction_plant`` and ``lc_pid`` each hold an identical copy of this file (neither
depends on the other); ``test/test_transport_copies.py`` keeps them identical.
"""

from __future__ import annotations

import math
import operator
import re
import struct
from collections.abc import Callable, Sequence
from typing import Any

JointStateTuple = tuple[int, int, tuple[str, ...], tuple[float, ...], tuple[float, ...],
                        tuple[float, ...]]
"""``(sec, nanosec, names, position, velocity, effort)`` of one JointState."""

_BYTE_ORDER = {0x00: ">", 0x01: "<"}  # CDR_BE, CDR_LE: byte 1 of the encapsulation header
_SENTINELS = {"i": 0x5A3C1E2D, "I": 0x2B4D6F01}
_U32 = struct.Struct("<I")
_FIELD = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def _parse_joint_state(data: bytes) -> JointStateTuple:
    """Decode one serialised JointState (plain CDR, either byte order), field by field.

    Alignment is relative to byte 4, after the encapsulation header. The general path of
    :class:`JointStateDecoder` (raises ValueError as documented there).
    """
    order = _BYTE_ORDER.get(data[1]) if len(data) >= 4 and data[0] == 0 else None
    if order is None:
        raise ValueError(f"JointState payload must be plain CDR, got header {data[:4]!r}")
    u32 = struct.Struct(order + "I")
    try:
        sec, nsec = struct.unpack_from(order + "iI", data, 4)
        pos = 12  # 4 encapsulation + 8 stamp
        (n,) = u32.unpack_from(data, pos)
        pos += 4 + n  # frame_id
        pos += (-(pos - 4)) % 4
        (count,) = u32.unpack_from(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (n,) = u32.unpack_from(data, pos)
            if n < 1 or pos + 4 + n > len(data):
                raise ValueError("bad string length")
            names.append(data[pos + 4: pos + 3 + n].decode())
            pos += 4 + n
        arrays: list[tuple[float, ...]] = []
        for _ in range(3):
            pos += (-(pos - 4)) % 4
            (count,) = u32.unpack_from(data, pos)
            pos += 4
            if count:
                pos += (-(pos - 4)) % 8
                arrays.append(struct.unpack_from(f"{order}{count}d", data, pos))
                pos += 8 * count
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as err:
        raise ValueError(f"malformed JointState payload: {err}") from None
    return sec, nsec, tuple(names), arrays[0], arrays[1], arrays[2]


class JointStateDecoder:
    """The JointState decoder: a general field-by-field parser with a learnt fast path.

    Calling it with a serialised ``sensor_msgs/msg/JointState`` (plain CDR, either byte order)
    returns a :data:`JointStateTuple`. A lock-step peer sends the same names and array lengths
    every time; after one full parse of a little-endian message the layout becomes one
    ``struct`` that unpacks everything at once, and the fixed fields (encapsulation kind,
    lengths, counts, frame_id and name bytes) are compared with the learnt ones. Any other
    message takes the general parser (and is learnt in turn).

    Raises
    ------
    ValueError
        (When called.) For an encapsulation other than plain CDR, a payload too short for what
        it declares, or a bad string.

    Examples
    --------
    >>> import struct
    >>> msg = (b"\\x00\\x01\\x00\\x00" + struct.pack("<iI", 3, 7) + struct.pack("<I", 1) + b"\\x00"
    ...        + b"\\x00" * 3 + struct.pack("<I", 1) + struct.pack("<I", 2) + b"j\\x00"
    ...        + b"\\x00" * 2 + struct.pack("<I", 1) + struct.pack("<d", 0.5)
    ...        + struct.pack("<I", 0) + struct.pack("<I", 0))
    >>> decode = JointStateDecoder()
    >>> decode(msg), decode(msg[:8] + struct.pack("<I", 8) + msg[12:])  # learnt, then fast
    ((3, 7, ('j',), (0.5,), (), ()), (3, 8, ('j',), (0.5,), (), ()))
    """

    def __init__(self) -> None:
        self._fast: tuple[Any, ...] | None = None

    def __call__(self, data: bytes) -> JointStateTuple:
        f = self._fast
        if f is not None and len(data) == f[0]:
            v = f[1].unpack(data)
            if f[2](v) == f[3]:
                s = f[4]
                return v[1], v[2], f[5], v[s[0]], v[s[1]], v[s[2]]
        out = _parse_joint_state(data)
        self._learn(data, out)
        return out

    def _learn(self, data: bytes, out: JointStateTuple) -> None:
        self._fast = None
        if data[1] != 0x01:
            return  # big-endian peers are rare: the general parser serves them
        fmt = ["<2s2xiI"]  # the encapsulation kind is a fixed field too
        fixed_idx: list[int] = [0]
        fixed: list[Any] = [data[:2]]
        pos, vi = 12, 3

        def field(code: str, value: Any, size: int) -> None:
            nonlocal pos, vi
            fmt.append(code)
            fixed_idx.append(vi)
            fixed.append(value)
            vi += 1
            pos += size

        def align(a: int) -> None:
            nonlocal pos
            pad = (-(pos - 4)) % a
            if pad:
                fmt.append(f"{pad}x")
                pos += pad

        (n,) = _U32.unpack_from(data, pos)
        field("I", n, 4)
        field(f"{n}s", data[pos:pos + n], n)
        align(4)
        field("I", len(out[2]), 4)
        for _ in out[2]:
            align(4)
            (n,) = _U32.unpack_from(data, pos)
            field("I", n, 4)
            field(f"{n}s", data[pos:pos + n], n)
        slices = []
        for arr in out[3:6]:
            align(4)
            field("I", len(arr), 4)
            if arr:
                align(8)
                fmt.append(f"{len(arr)}d")
                pos += 8 * len(arr)
            slices.append(slice(vi, vi + len(arr)))
            vi += len(arr)
        st = struct.Struct("".join(fmt))
        if pos != len(data) or st.size != len(data):
            return  # trailing bytes (e.g. DDS padding): the general parser serves this layout
        self._fast = (len(data), st, operator.itemgetter(*fixed_idx), tuple(fixed), slices,
                      out[2])


def _setter(path: str) -> Callable[[Any, Any], None]:
    """``setter(msg, value)`` assigning ``value`` to ``msg.<path>`` (``a.b.c`` or ``a.b[0]``)."""
    *parents, last = path.split(".")
    m = _FIELD.match(last)
    if m is None or not all(_FIELD.match(p) and "[" not in p for p in parents):
        raise ValueError(f"field path must look like a.b.c or a.b[0], got path={path!r}")
    attr, index = m.group(1), m.group(2)

    def owner(msg: Any) -> Any:
        for p in parents:
            msg = getattr(msg, p)
        return msg

    if index is None:
        return lambda msg, value: setattr(owner(msg), attr, value)
    i = int(index)

    def set_item(msg: Any, value: Any) -> None:
        getattr(owner(msg), attr)[i] = value

    return set_item


class CdrTemplate:
    """Packer for a message whose layout is fixed except for a few scalar fields.

    Parameters
    ----------
    msg : ROS message
        The message with every other field set (strings, array lengths); it is modified.
    fields : sequence of (code, path)
        ``struct`` code (``"i"``, ``"I"``, ``"d"``) and attribute path (``"header.stamp.sec"``,
        ``"effort[0]"``) of each variable field, in wire order.

    Notes
    -----
    The offsets are found by serialising ``msg`` with distinct sentinel values, and the result
    is checked by deserialising a packed probe (rclpy, imported here and only here).

    Raises
    ------
    RuntimeError
        The serialised template is not little-endian CDR, a sentinel is not found exactly once,
        or the packed probe does not read back as the message.
    """

    def __init__(self, msg: Any, fields: Sequence[tuple[str, str]]) -> None:
        from rclpy.serialization import deserialize_message, serialize_message

        setters = [_setter(path) for _, path in fields]
        sentinels = []
        for n, ((code, _), setter) in enumerate(zip(fields, setters, strict=True)):
            s = _SENTINELS[code] + n if code in _SENTINELS else 1.2345678912345e-300 * (n + 3)
            setter(msg, s)
            sentinels.append(s)
        data = serialize_message(msg)
        if len(data) < 4 or data[1] != 0x01:
            raise RuntimeError("not little-endian CDR")
        fmt, pos, chunks = "<", 0, []
        for (code, path), s in zip(fields, sentinels, strict=True):
            pat = struct.pack("<" + code, s)
            off = data.find(pat, pos)
            if off < 0 or data.find(pat, off + 1) >= 0:
                raise RuntimeError(f"field {path} not found once in the serialised template")
            chunks.append(data[pos:off])
            fmt += f"{off - pos}s{code}"
            pos = off + len(pat)
        chunks.append(data[pos:])
        fmt += f"{len(data) - pos}s"
        self._struct = struct.Struct(fmt)
        self._chunks = chunks
        # the argument list of one pack, chunks in place; values go into the odd slots
        self._args: list[Any] = [None] * (2 * len(chunks) - 1)
        self._args[0::2] = chunks
        # Check: what we pack is read back by rclpy as the message with those values.
        probe = [(-3 if c == "i" else 7) if c in "iI" else 0.125 * (n + 1)
                 for n, (c, _) in enumerate(fields)]
        for setter, v in zip(setters, probe, strict=True):
            setter(msg, v)
        back = deserialize_message(self.pack(*probe), type(msg))
        if repr(back) != repr(msg):  # repr: NaN fields compare equal
            raise RuntimeError("pre-serialised template does not round-trip")

    def pack(self, *values: Any) -> bytes:
        """The serialised message with ``values`` in the fields' places, in order.

        One value per field (a JointState of N joints has 2 + 3 N); the hot paths call this once
        per sample (a slice assignment and one ``struct`` call: under 1 us for 6 joints).

        Raises
        ------
        ValueError
            If the number of values is not the number of fields.
        """
        args = self._args.copy()
        args[1::2] = values  # ValueError for a wrong count: the slice has one slot per field
        return self._struct.pack(*args)

    @property
    def fields(self) -> int:
        """How many values :meth:`pack` takes."""
        return len(self._chunks) - 1

    @property
    def chunks(self) -> list[bytes]:
        """The fixed byte runs around the fields (for an unrolled ``struct`` call)."""
        return self._chunks

    @property
    def struct(self) -> struct.Struct:
        """The ``struct`` of chunks and fields, alternating (chunk first and last)."""
        return self._struct


def joint_state_template(names: Sequence[str],
                         variable: Sequence[str] = ("position", "velocity", "effort"),
                         ) -> CdrTemplate:
    """A :class:`CdrTemplate` of a ``sensor_msgs/JointState`` over the joints ``names``.

    Its :meth:`CdrTemplate.pack` takes the stamp (``sec``, ``nanosec``), then for each array named
    in ``variable``, in JointState order (position, velocity, effort), one value per joint. The
    other arrays are NaN for every joint (ros2_control's "no value on this interface"), so every
    array is filled.

    Raises
    ------
    ValueError
        If ``names`` is empty or repeats a name, or ``variable`` names no JointState array.
    """
    from sensor_msgs.msg import JointState

    arrays = ("position", "velocity", "effort")
    names = [str(n) for n in names]
    if not names or len(set(names)) != len(names):
        raise ValueError(f"names must be distinct and non-empty, got names={names!r}")
    if not variable or any(a not in arrays for a in variable):
        raise ValueError(f"variable must name arrays of {arrays}, got variable={variable!r}")
    n = len(names)
    msg = JointState(name=names, **{a: [0.0 if a in variable else math.nan] * n
                                    for a in arrays})
    fields = [("i", "header.stamp.sec"), ("I", "header.stamp.nanosec")]
    fields += [("d", f"{a}[{j}]") for a in arrays if a in variable for j in range(n)]
    return CdrTemplate(msg, fields)
