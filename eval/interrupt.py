"""Ctrl-C for the CLI: stop promptly, print ``interrupted``, exit 130, never leave a half-written
result.

Recommended import: ``from eval import interrupt``.

``python -m eval`` installs :func:`handler` for SIGINT before anything else. Outside a run
(imports, Hydra composing the config, between the jobs of a sweep) nothing is being written,
so the process leaves at once. Inside a run (:func:`armed`, around ``eval.runner.run``) the
handler only records the interrupt: raising from a signal handler can land inside a library
callback (numba's kernels turn it into a ``SystemError``) or be swallowed by a bare
``except:``. The runner calls :func:`check` after every filter step (after every compiled
chunk, at most ``output.snapshot_every`` steps) and before writing the outputs; it raises
``KeyboardInterrupt``, which the CLI turns into exit code 130. Outputs are written atomically,
so nothing half-written is left either way. A second Ctrl-C leaves at once. Without the handler
installed (library use, tests) :func:`check` does nothing.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Iterator
from types import FrameType

_state = {"installed": False, "armed": False, "interrupted": False}


def _leave() -> None:
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os.write(2, b"interrupted\n")
    os._exit(130)


def handler(signum: int, frame: FrameType | None) -> None:
    """The SIGINT handler (see the module docstring)."""
    if _state["interrupted"] or not _state["armed"]:
        _leave()
    _state["interrupted"] = True  # the runner's next check() stops the run


def install() -> None:
    """Install :func:`handler` for SIGINT (the CLI does, before its imports)."""
    signal.signal(signal.SIGINT, handler)
    _state["installed"] = True


@contextlib.contextmanager
def armed() -> Iterator[None]:
    """Inside: Ctrl-C is recorded for :func:`check` instead of leaving at once."""
    _state["armed"] = True
    try:
        yield
    finally:
        _state["armed"] = False


def check() -> None:
    """Raise ``KeyboardInterrupt`` if Ctrl-C was pressed (even if something swallowed it)."""
    if _state["interrupted"]:
        raise KeyboardInterrupt
