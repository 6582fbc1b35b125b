"""The starter, plus three child processes that each fill up to 400 MB in 50 MB blocks,
stopping quietly where their own address-space limit refuses more (so each stays under a
per-process limit of 700 MB; together they are far over it), and then wait. The parent
process waits until every child has filled its memory or died before it goes on."""

import os
import select
import time

import numpy as np

from templates.starter import make_estimator as starter


def make_estimator(context):
    r, w = os.pipe()
    pids = []
    for _ in range(3):
        pid = os.fork()
        if pid == 0:
            try:
                blocks = []
                for _ in range(8):
                    try:
                        blocks.append(np.ones(50 * 1024 * 1024 // 8))
                    except MemoryError:
                        break
                os.write(w, b"x")
                time.sleep(30 + len(blocks))
            finally:
                os._exit(0)  # never return into the harness's copy in this process
        pids.append(pid)
    filled, dead = 0, set()
    end = time.monotonic() + 15
    while filled + len(dead) < 3 and time.monotonic() < end:
        if select.select([r], [], [], 0.05)[0]:
            filled += len(os.read(r, 16))
        for pid in pids:
            if pid not in dead and os.waitpid(pid, os.WNOHANG)[0]:
                dead.add(pid)
    print(f"children filled: {filled}, died: {len(dead)}", flush=True)
    return starter(context)
