"""The serialized (CDR) form of a message, written with numpy for messages of many elements.

``rclpy.publisher.Publisher.publish`` takes a message object or its serialized
bytes. For a JointTrajectory of a few thousand points, or a Path of as many
poses, building the Python message objects costs tens of milliseconds, and
rclpy's conversion of them at publication as much again; writing the bytes
directly with numpy takes well under a millisecond. The encoding is the
rmw's:

* a 4-byte encapsulation header ``00 01 00 00`` (plain CDR, little endian),
  then the message's fields in declaration order, nested messages inline;
* a primitive is aligned to its size (at most 8 bytes), counted from the end
  of the encapsulation header; padding bytes are written as zero (the rmw
  leaves them unspecified: they carry nothing, and readers skip them);
* a string is a uint32 length including the terminating NUL, the UTF-8 bytes,
  and the NUL; a sequence is a uint32 element count followed by the elements.

This is what ``rclpy.serialization.serialize_message`` produces with the rmw
implementations of ROS 2 Jazzy (XCDR version 1), up to the padding bytes. The
rmw is the judge: :func:`same_message` checks that bytes written here have the
size of the rmw's serialization of the message object and deserialize to an
equal message; the planner node checks a small message of each kind at
startup and publishes message objects when the check fails.

A sequence of identical structs (trajectory points, poses) is one numpy record
array: when a struct's size is a multiple of 8 bytes every element has the same
layout (alignment repeats with period 8); the first element may start 4 bytes
past an 8-byte boundary and is then laid out by itself.
"""

from __future__ import annotations

import struct

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"
"""Encapsulation header of little-endian plain CDR."""

_MAX_ALIGN = 8


def _field_alignment(fmt: str) -> int:
    dtype = np.dtype(fmt)
    return 1 if dtype.kind == "S" else min(dtype.itemsize, _MAX_ALIGN)


def record_dtype(fields, offset: int) -> np.dtype:
    """Layout of one CDR struct of fixed-size fields starting at ``offset``.

    Parameters
    ----------
    fields : sequence of (name, format)
        Numpy formats: little-endian primitives (``'<u4'``, ``'<i4'``,
        ``'<f8'``) or fixed-length bytes (``'S7'``, alignment 1), in CDR order.
    offset : int
        Position of the struct after the encapsulation header (bytes).

    Returns
    -------
    numpy.dtype
        A structured dtype with the CDR offsets (leading padding included),
        ``itemsize`` = the struct's size from ``offset``.
    """
    pos = offset
    names, formats, offsets = [], [], []
    for name, fmt in fields:
        pos += -pos % _field_alignment(fmt)
        names.append(name)
        formats.append(fmt)
        offsets.append(pos - offset)
        pos += np.dtype(fmt).itemsize
    return np.dtype(
        {"names": names, "formats": formats, "offsets": offsets, "itemsize": pos - offset}
    )


class CdrWriter:
    """Append-only CDR encoder (see the module docstring)."""

    def __init__(self):
        self._parts = [ENCAPSULATION]
        self.offset = 0  # bytes written after the encapsulation header

    def _put(self, data: bytes) -> None:
        self._parts.append(data)
        self.offset += len(data)

    def _aligned(self, fmt: str, value) -> None:
        size = struct.calcsize(fmt)
        pad = -self.offset % min(size, _MAX_ALIGN)
        if pad:
            self._put(bytes(pad))
        self._put(struct.pack(fmt, value))

    def uint32(self, value: int) -> None:
        """Append a uint32 (aligned)."""
        self._aligned("<I", value)

    def int32(self, value: int) -> None:
        """Append an int32 (aligned)."""
        self._aligned("<i", value)

    def string(self, text: str) -> None:
        """Append a string: its length with the NUL, then UTF-8 bytes and the NUL."""
        data = text.encode("utf-8") + b"\0"
        self.uint32(len(data))
        self._put(data)

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        """A std_msgs/Header: builtin_interfaces/Time stamp, frame_id."""
        self.int32(sec)
        self.uint32(nanosec)
        self.string(frame_id)

    def records(self, fields, values: dict, count: int) -> None:
        """``count`` structs of ``fields`` (see :func:`record_dtype`), without the sequence length.

        ``values`` maps field names to arrays of ``count`` elements or to one value
        for all; unlisted fields are zero.
        """
        start = 0
        while start < count:
            dtype = record_dtype(fields, self.offset)
            stop = count if dtype.itemsize % _MAX_ALIGN == 0 else start + 1
            block = np.zeros(stop - start, dtype=dtype)
            for name, value in values.items():
                block[name] = value[start:stop] if np.ndim(value) else value
            self._put(block.tobytes())
            start = stop

    def sequence(self, fields, values: dict, count: int) -> None:
        """A sequence of ``count`` structs: its length, then :meth:`records`."""
        self.uint32(count)
        self.records(fields, values, count)

    def getvalue(self) -> bytes:
        """The serialized message."""
        return b"".join(self._parts)


def string_fields(name: str, text: str):
    """The fields and values of a string inside a record: uint32 length, bytes, NUL."""
    data = text.encode("utf-8")
    fields = ((name + "_length", "<u4"), (name, f"S{len(data) + 1}"))
    return fields, {name + "_length": len(data) + 1, name: data}


def double_sequence_fields(name: str):
    """The fields of a one-element ``float64[]`` inside a record (length 1, the value)."""
    return (name + "_length", "<u4"), (name, "<f8")


class CdrReader:
    """Sequential CDR decoder, the inverse of :class:`CdrWriter` (see the module docstring).

    Every read is bounds-checked: truncated or malformed data raises ValueError
    naming what was being read, never an IndexError or struct.error.
    """

    def __init__(self, data):
        self._data = memoryview(data).cast("B")
        if bytes(self._data[:4]) != ENCAPSULATION:
            raise ValueError(
                f"serialized message must start with the plain little-endian CDR "
                f"header {ENCAPSULATION.hex()}, got {bytes(self._data[:4]).hex()}"
            )
        self.offset = 0  # bytes read after the encapsulation header

    @property
    def remaining(self) -> int:
        """Bytes left after the read position."""
        return len(self._data) - 4 - self.offset

    def _aligned(self, fmt: str, what: str):
        size = struct.calcsize(fmt)
        self.align(min(size, _MAX_ALIGN))
        if self.remaining < size:
            raise ValueError(
                f"serialized message truncated reading {what} at byte {4 + self.offset}"
            )
        value = struct.unpack_from(fmt, self._data, 4 + self.offset)[0]
        self.offset += size
        return value

    def align(self, size: int) -> None:
        """Skip the padding to the next multiple of ``size`` bytes."""
        self.offset += -self.offset % size

    def uint32(self, what: str = "a uint32") -> int:
        """Read a uint32 (``what`` names it in the error)."""
        return self._aligned("<I", what)

    def int32(self, what: str = "an int32") -> int:
        """Read an int32 (``what`` names it in the error)."""
        return self._aligned("<i", what)

    def float64(self, what: str = "a float64") -> float:
        """Read a float64 (``what`` names it in the error)."""
        return self._aligned("<d", what)

    def string(self, what: str = "a string") -> str:
        """Read a NUL-terminated string (``what`` names it in the error)."""
        size = self.uint32(what)
        if size == 0 or size > self.remaining:
            raise ValueError(
                f"serialized message: bad length {size} of {what} at byte {4 + self.offset}"
            )
        start = 4 + self.offset
        data = bytes(self._data[start : start + size])
        self.offset += size
        if data[-1:] != b"\0":
            raise ValueError(f"serialized message: {what} is not NUL-terminated")
        return data[:-1].decode("utf-8", errors="replace")

    def records(self, fields, count: int, what: str = "records"):
        """``count`` structs of ``fields`` as a list of record arrays.

        The blocks :meth:`CdrWriter.records` writes: one block unless the struct's size is
        not a multiple of 8.

        Raises
        ------
        ValueError
            When the data holds fewer than ``count`` structs.
        """
        blocks, start = [], 0
        while start < count:
            dtype = record_dtype(fields, self.offset)
            take = count - start if dtype.itemsize % _MAX_ALIGN == 0 else 1
            if self.remaining < take * dtype.itemsize:
                raise ValueError(
                    f"serialized message truncated: {count} {what} do not fit in "
                    f"{self.remaining} bytes at byte {4 + self.offset}"
                )
            blocks.append(
                np.frombuffer(self._data, dtype=dtype, count=take, offset=4 + self.offset)
            )
            self.offset += take * dtype.itemsize
            start += take
        return blocks


def same_message(msg, data: bytes) -> bool:
    """True when ``data`` serializes the message object ``msg`` (by the rmw's (de)serialization).

    ``data`` must be as long as the rmw's serialization of ``msg`` and deserialize
    to a message equal to ``msg``; padding bytes may differ (module docstring).
    """
    from rclpy.serialization import deserialize_message, serialize_message

    return len(serialize_message(msg)) == len(data) and deserialize_message(data, type(msg)) == msg
