"""The wire format between the grading parent and the child that runs a submission.

Recommended import: ``from eval.grading import protocol``.

Messages are JSON objects framed by a 4-byte big-endian length. JSON (never pickle) because the
parent reads what untrusted code wrote: decoding JSON cannot run code, and :func:`recv` refuses
frames longer than ``max_bytes``. Floats travel as their ``repr`` (``json`` round-trips float64
exactly), so the numbers the child sees are the numbers the parent holds, bit for bit; NaN is
allowed (``NaN`` literal) so a submission returning NaN is reported, not a decoding error.
"""

from __future__ import annotations

import json
import os
import select
import struct
import time
from typing import Any

HEADER = struct.Struct(">I")
#: Largest frame either side accepts (a step message is a few hundred bytes).
MAX_FRAME_BYTES = 1 << 20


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


def send(fd: int, obj: dict[str, Any]) -> None:
    """Write one frame to ``fd`` (blocking until written)."""
    data = memoryview(encode(obj))
    while data:
        n = os.write(fd, data)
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


def recv(
    fd: int, deadline: float | None = None, max_bytes: int = MAX_FRAME_BYTES
) -> dict[str, Any]:
    """Read one frame from ``fd``; ``deadline`` is a :func:`time.monotonic` instant or None."""
    (length,) = HEADER.unpack(_read_exact(fd, HEADER.size, deadline))
    if length > max_bytes:
        raise ProtocolError(f"frame of {length} bytes announced; the limit is {max_bytes}")
    body = _read_exact(fd, length, deadline)
    try:
        obj = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        raise ProtocolError("frame is not valid JSON") from None
    if not isinstance(obj, dict):
        raise ProtocolError("frame is not a JSON object")
    return obj
