"""The starter, plus three child processes that each fill 400 MB (each under a per-process
limit of 700 MB; together far over it) and then wait."""

import os
import time

import numpy as np

from templates.starter import make_estimator as starter


def make_estimator(context):
    for _ in range(3):
        if os.fork() == 0:
            try:
                block = np.ones(400 * 1024 * 1024 // 8)
                time.sleep(30 + float(block[0]))
            finally:
                os._exit(0)  # never return into the harness's copy in this process
    time.sleep(3)
    return starter(context)
