"""Answers the harness with one frame of 200,000 nested ``[`` (a JSON parser's recursion
bomb) written straight to the protocol pipe, then waits."""

import os
import struct
import sys
import time


def make_estimator(context):
    out_fd = int(sys.argv[sys.argv.index("--out-fd") + 1])
    body = b"[" * 200_000
    os.write(out_fd, struct.pack(">I", len(body)) + body)
    time.sleep(60)
