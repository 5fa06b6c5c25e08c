"""Plain CDR (XCDR1, little endian), the payload of every ROS 2 message (pure).

A payload is the 4-byte encapsulation header ``00 01 oo pp`` (CDR_LE; two option bytes,
the low two bits of the last one the count of padding bytes appended at the end, which
some serializers add to reach a multiple of 4), then the fields in declaration order.
Each primitive is aligned to its own size (at most 8) *relative to the end of the
header*; a string is its ``uint32`` length counting the terminating NUL, its UTF-8 bytes,
and the NUL; a fixed array is its elements without a length.

:class:`CdrWriter` writes zeros into alignment padding; rclpy's serializer (Fast CDR)
leaves those bytes as they were in its buffer, so two encodings of the same message agree
everywhere but at :attr:`CdrWriter.padding`. :class:`CdrReader` skips padding unread and
refuses a payload that is truncated, has trailing bytes, another encapsulation or a
malformed string with :class:`~anicov.fields.InputError` (never ``struct.error`` or
``IndexError``). It does not refuse NaN or infinite numbers: CDR carries them, and
whoever uses a field says whether it must be finite (:mod:`anicov.ros2.face`).
"""

from __future__ import annotations

import struct

from anicov.fields import InputError

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
"""The header the writer emits: plain CDR, little endian, no options."""

_INT32 = struct.Struct("<i")
_UINT32 = struct.Struct("<I")
_FLOAT64 = struct.Struct("<d")
_HEADER_SIZE = 4


class CdrWriter:
    """Builds one CDR_LE payload.

    Call the ``write_*`` methods in field order, then :meth:`finish`.

    Attributes
    ----------
    padding : list of (int, int)
        ``(offset, length)`` of each run of alignment padding, offsets counted from the
        start of the payload (header included).
    """

    def __init__(self) -> None:
        self._buffer = bytearray(ENCAPSULATION_CDR_LE)
        self.padding: list[tuple[int, int]] = []

    def _align(self, size: int) -> None:
        gap = -(len(self._buffer) - _HEADER_SIZE) % size
        if gap:
            self.padding.append((len(self._buffer), gap))
            self._buffer.extend(bytes(gap))

    def write_int32(self, value: int) -> None:
        """A signed 32-bit integer (``struct.error`` if out of range: a programming error)."""
        self._align(4)
        self._buffer += _INT32.pack(value)

    def write_uint32(self, value: int) -> None:
        """An unsigned 32-bit integer."""
        self._align(4)
        self._buffer += _UINT32.pack(value)

    def write_float64(self, value: float) -> None:
        """An IEEE 754 double, aligned to 8."""
        self._align(8)
        self._buffer += _FLOAT64.pack(value)

    def write_float64_array(self, values) -> None:
        """A fixed-length array of doubles (no length prefix), aligned to 8."""
        values = tuple(values)
        self._align(8)
        self._buffer += struct.pack(f"<{len(values)}d", *values)

    def write_string(self, value: str) -> None:
        """A string: ``uint32`` byte length including the NUL, UTF-8 bytes, NUL."""
        data = value.encode("utf-8")
        self.write_uint32(len(data) + 1)
        self._buffer += data
        self._buffer.append(0)

    def finish(self) -> bytes:
        """The payload, header included."""
        return bytes(self._buffer)


class CdrReader:
    """Reads the fields of one CDR_LE payload in order; :meth:`done` checks the end.

    Parameters
    ----------
    data : bytes-like
        The payload, header included.
    what : str
        Field path for error messages (e.g. ``"geometry_msgs/msg/Twist"``).

    Raises
    ------
    InputError
        If ``data`` is not bytes or shorter than the header, or the header is not plain
        CDR little endian (``00 01``).
    """

    def __init__(self, data, what: str) -> None:
        if not isinstance(data, bytes | bytearray | memoryview):
            raise InputError(
                f"{what}: expected CDR bytes, got {type(data).__name__}", kind="bad_type"
            )
        self._data = bytes(data)
        self._what = what
        if len(self._data) < _HEADER_SIZE:
            raise InputError(
                f"{what}: expected a 4-byte CDR header, got {len(self._data)} byte(s)",
                kind="bad_shape",
            )
        if self._data[:2] != ENCAPSULATION_CDR_LE[:2] or self._data[2] != 0 or self._data[3] > 3:
            raise InputError(
                f"{what}: expected the CDR_LE encapsulation 00 01 00 0[0-3], "
                f"got {self._data[:4].hex(' ')}"
            )
        self._end = len(self._data) - (self._data[3] & 0x3)
        self._offset = _HEADER_SIZE

    def _take(self, size: int, align: int, field: str) -> int:
        """Offset of ``size`` bytes after aligning to ``align``; refuses truncation."""
        start = self._offset + (-(self._offset - _HEADER_SIZE) % align)
        if start + size > self._end:
            raise InputError(
                f"{self._what}.{field}: truncated payload ({self._end} bytes, "
                f"{start + size} needed)",
                kind="bad_shape",
            )
        self._offset = start + size
        return start

    def read_int32(self, field: str) -> int:
        """A signed 32-bit integer; ``field`` names it in errors."""
        return _INT32.unpack_from(self._data, self._take(4, 4, field))[0]

    def read_uint32(self, field: str) -> int:
        """An unsigned 32-bit integer."""
        return _UINT32.unpack_from(self._data, self._take(4, 4, field))[0]

    def read_float64(self, field: str) -> float:
        """A double (NaN and infinities pass)."""
        return _FLOAT64.unpack_from(self._data, self._take(8, 8, field))[0]

    def read_float64_array(self, length: int, field: str) -> tuple[float, ...]:
        """A fixed array of ``length`` doubles."""
        start = self._take(8 * length, 8, field)
        return struct.unpack_from(f"<{length}d", self._data, start)

    def read_string(self, field: str) -> str:
        """A string; refuses a zero length, a missing NUL and invalid UTF-8."""
        size = self.read_uint32(field)
        if size == 0:
            raise InputError(f"{self._what}.{field}: string length 0 (a NUL is required)")
        start = self._take(size, 1, field)
        raw = self._data[start : start + size]
        if raw[-1] != 0:
            raise InputError(f"{self._what}.{field}: string without its terminating NUL")
        try:
            text = raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(f"{self._what}.{field}: string is not valid UTF-8") from None
        if "\x00" in text:
            raise InputError(f"{self._what}.{field}: string with a NUL inside")
        return text

    def done(self) -> None:
        """Refuse bytes left after the last field (beyond the declared end padding)."""
        if self._offset != self._end:
            raise InputError(
                f"{self._what}: {self._end - self._offset} unexpected byte(s) after the last field",
                kind="bad_shape",
            )
