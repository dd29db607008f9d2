"""Schema-free reading of serialised ``sensor_msgs/msg/JointState`` (no rclpy).

The plant node reads its commands with it on the lock-step hot path, and ``lc_monitor`` reads
recorded bags with it; ``pid_controller`` keeps its own copy because it depends on nothing of ours.
"""

from __future__ import annotations

import struct

U32 = struct.Struct("<I")
STAMP = struct.Struct("<iI")

JointStateTuple = tuple[int, int, tuple[str, ...], tuple[float, ...], tuple[float, ...],
                        tuple[float, ...]]


def parse_joint_state(data: bytes) -> JointStateTuple | None:
    """``(sec, nanosec, names, position, velocity, effort)`` of a little-endian CDR JointState.

    Returns None when the payload is not little-endian CDR (the caller then uses a schema
    decoder). Alignment is relative to byte 4, after the encapsulation header.

    Raises
    ------
    ValueError
        For a payload too short for what it declares, or a bad string.

    Examples
    --------
    >>> import struct
    >>> msg = (b"\\x00\\x01\\x00\\x00" + struct.pack("<iI", 3, 7) + struct.pack("<I", 1) + b"\\x00"
    ...        + b"\\x00" * 3 + struct.pack("<I", 1) + struct.pack("<I", 2) + b"j\\x00"
    ...        + b"\\x00" * 2 + struct.pack("<I", 1) + struct.pack("<d", 0.5)
    ...        + struct.pack("<I", 0) + struct.pack("<I", 0))
    >>> parse_joint_state(msg)
    (3, 7, ('j',), (0.5,), (), ())
    """
    if len(data) < 4 or data[1] != 0x01:
        return None
    try:
        sec, nsec = STAMP.unpack_from(data, 4)
        pos = 12  # 4 encapsulation + 8 stamp
        (n,) = U32.unpack_from(data, pos)
        pos += 4 + n  # frame_id
        pos += (-(pos - 4)) % 4
        (count,) = U32.unpack_from(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pos += (-(pos - 4)) % 4
            (n,) = U32.unpack_from(data, pos)
            if n < 1 or pos + 4 + n > len(data):
                raise ValueError("bad string length")
            names.append(data[pos + 4: pos + 3 + n].decode())
            pos += 4 + n
        arrays: list[tuple[float, ...]] = []
        for _ in range(3):
            pos += (-(pos - 4)) % 4
            (count,) = U32.unpack_from(data, pos)
            pos += 4
            if count:
                pos += (-(pos - 4)) % 8
                arrays.append(struct.unpack_from(f"<{count}d", data, pos))
                pos += 8 * count
            else:
                arrays.append(())
    except (struct.error, UnicodeDecodeError) as err:
        raise ValueError(f"malformed JointState payload: {err}") from None
    return sec, nsec, tuple(names), arrays[0], arrays[1], arrays[2]
