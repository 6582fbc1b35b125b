"""Writes a well-formed reply for every step to the protocol pipe without ever reading its
input, then sleeps: the harness's writes fill the pipe and must time out, not block."""

import json
import os
import struct
import sys
import time


def frame(obj):
    body = json.dumps(obj).encode()
    return struct.pack(">I", len(body)) + body


def make_estimator(context):
    out_fd = int(sys.argv[sys.argv.index("--out-fd") + 1])
    os.write(out_fd, frame({"type": "ready", "pose_indices": [0, 1, 2], "dim": 3}))
    for k in range(context.n_steps):
        os.write(out_fd, frame({"type": "step", "k": k, "mean": [0.0, 0.0, 0.0], "cov": None}))
    time.sleep(600)
