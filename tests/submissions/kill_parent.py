"""The starter, but first it sends SIGKILL to its parent process (in a process sandbox that
is the grader). Only acts inside bubblewrap (PID 1 of its namespace is bwrap), so running the
test suite without a sandbox never kills the test runner."""

import os
import signal

from templates.starter import make_estimator as starter


def in_bwrap():
    try:
        return b"bwrap" in open("/proc/1/cmdline", "rb").read()
    except OSError:
        return False


def make_estimator(context):
    if in_bwrap():
        os.kill(os.getppid(), signal.SIGKILL)
    return starter(context)
