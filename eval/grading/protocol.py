"""The wire format between the grading parent and the child that runs a submission.

Recommended import: ``from eval.grading import protocol``.

Messages are JSON objects framed by a 4-byte big-endian length. JSON (never pickle) because the
parent reads what untrusted code wrote: decoding JSON cannot run code, and :func:`recv` refuses
frames longer than ``max_bytes``. Floats travel as their ``repr`` (``json`` round-trips float64
exactly), so the numbers the child sees are the numbers the parent holds, bit for bit; NaN is
allowed (``NaN`` literal) so a submission returning NaN is reported, not a decoding error.

Nothing the other side does can hang or crash the reader: :func:`send` and :func:`recv` take a
deadline (the writer's descriptor is non-blocking and waits with ``select``, so a child that
never reads its input cannot block the parent in a write), and :func:`decode` checks a frame's
length and its bracket nesting (at most :data:`MAX_DEPTH`) *before* ``json.loads`` sees it, so a
reply of 200,000 nested ``[`` is a :class:`ProtocolError`, not a ``RecursionError``.
"""

from __future__ import annotations

import json
import os
import re
import select
import struct
import time
from typing import Any

import numpy as np

HEADER = struct.Struct(">I")
#: Largest frame either side accepts (a step message is a few hundred bytes).
MAX_FRAME_BYTES = 1 << 20
#: Deepest bracket nesting a frame may have (the protocol's messages nest three levels).
MAX_DEPTH = 16

_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
_OPEN = np.zeros(256, dtype=np.int8)
_OPEN[[ord("["), ord("{")]] = 1
_OPEN[[ord("]"), ord("}")]] = -1


class ProtocolError(Exception):
    """The other side sent something that is not a well-formed frame."""


class Timeout(Exception):
    """No complete frame arrived before the deadline."""


class Closed(Exception):
    """The other side closed the pipe (it exited or crashed)."""


def encode(obj: dict[str, Any]) -> bytes:
    body = json.dumps(obj, separators=(",", ":")).encode()
    if len(body) > MAX_FRAME_BYTES:
        raise ProtocolError(f"frame of {len(body)} bytes exceeds {MAX_FRAME_BYTES}")
    return HEADER.pack(len(body)) + body


def send(fd: int, obj: dict[str, Any], deadline: float | None = None) -> None:
    """Write one frame to ``fd``. With a ``deadline`` (a :func:`time.monotonic` instant) the
    write waits for room with ``select`` and raises :class:`Timeout` when the reader has not
    taken the whole frame by then (``fd`` should be non-blocking; a blocking ``fd`` is put in
    non-blocking mode for the write)."""
    data = memoryview(encode(obj))
    if deadline is None:
        while data:
            n = os.write(fd, data)
            data = data[n:]
        return
    if os.get_blocking(fd):
        os.set_blocking(fd, False)
    while data:
        wait = deadline - time.monotonic()
        if wait <= 0:
            raise Timeout
        _, ready, _ = select.select([], [fd], [], wait)
        if not ready:
            raise Timeout
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            continue
        data = data[n:]


def _read_exact(fd: int, n: int, deadline: float | None) -> bytes:
    chunks: list[bytes] = []
    remaining = n
    while remaining:
        if deadline is not None:
            wait = deadline - time.monotonic()
            if wait <= 0:
                raise Timeout
            ready, _, _ = select.select([fd], [], [], wait)
            if not ready:
                raise Timeout
        chunk = os.read(fd, min(remaining, 1 << 16))
        if not chunk:
            raise Closed
        chunks.append(chunk)
        remaining -= len(chunk)
    return b"".join(chunks)


def nesting_depth(body: bytes) -> int:
    """The deepest ``[``/``{`` nesting of a JSON text, brackets inside strings not counted
    (vectorised: a megabyte frame is checked in milliseconds). A frame with at most
    :data:`MAX_DEPTH` opening brackets in all returns their count (an upper bound) unscanned."""
    if body.count(b"[") + body.count(b"{") <= MAX_DEPTH:
        return body.count(b"[") + body.count(b"{")  # an upper bound, and small: no scan
    bare = _STRING.sub(b'""', body)
    if not bare:
        return 0
    steps = _OPEN[np.frombuffer(bare, dtype=np.uint8)]
    return int(np.cumsum(steps, dtype=np.int64).max(initial=0))


def decode(body: bytes, max_depth: int = MAX_DEPTH) -> dict[str, Any]:
    """Parse one frame body; anything but a JSON object nested at most ``max_depth`` deep is a
    :class:`ProtocolError` (checked before parsing)."""
    depth = nesting_depth(body)
    if depth > max_depth:
        raise ProtocolError(f"frame nested {depth} deep; the limit is {max_depth}")
    try:
        obj = json.loads(body)
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise ProtocolError("frame is not valid JSON") from None
    if not isinstance(obj, dict):
        raise ProtocolError("frame is not a JSON object")
    return obj


def recv(
    fd: int, deadline: float | None = None, max_bytes: int = MAX_FRAME_BYTES
) -> dict[str, Any]:
    """Read one frame from ``fd``; ``deadline`` is a :func:`time.monotonic` instant or None."""
    (length,) = HEADER.unpack(_read_exact(fd, HEADER.size, deadline))
    if length > max_bytes:
        raise ProtocolError(f"frame of {length} bytes announced; the limit is {max_bytes}")
    return decode(_read_exact(fd, length, deadline))
