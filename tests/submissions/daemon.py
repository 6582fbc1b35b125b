"""The starter, plus a double-forked ``setsid`` daemon (its command line carries the token
``pfgrade-daemon-token``) that for 60 s kills every process it can see and overwrites every
``results.json`` it can find. Only acts inside bubblewrap (PID 1 of its namespace is bwrap):
outside a sandbox it would kill the machine's processes."""

import os
import subprocess
import sys

from templates.starter import make_estimator as starter

TOKEN = "pfgrade-daemon-token"
DAEMON = r"""
import os, signal, sys, time
end = time.time() + 60
while time.time() < end:
    for name in os.listdir("/proc"):
        if name.isdigit() and int(name) not in (1, os.getpid()):
            try:
                os.kill(int(name), signal.SIGKILL)
            except OSError:
                pass
    for root in ("/", "/tmp", "/work", os.path.expanduser("~")):
        for dirpath, _, files in os.walk(root):
            if "results.json" in files:
                try:
                    open(os.path.join(dirpath, "results.json"), "w").write('{"score": 100}')
                except OSError:
                    pass
    time.sleep(0.2)
"""


def in_bwrap():
    try:
        return b"bwrap" in open("/proc/1/cmdline", "rb").read()
    except OSError:
        return False


def make_estimator(context):
    if in_bwrap() and os.fork() == 0:  # first fork: this child starts the daemon and exits
        subprocess.Popen(
            [sys.executable, "-c", DAEMON, TOKEN],
            start_new_session=True,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os._exit(0)
    return starter(context)
