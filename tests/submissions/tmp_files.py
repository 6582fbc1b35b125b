"""The starter, after writing four 60 MB files (names start with ``pfgrade-tmp-token``) to
``/tmp`` and to the temporary folder Python reports; a full disk is ignored."""

import os
import tempfile

from templates.starter import make_estimator as starter

BLOCK = b"\0" * (1024 * 1024)


def make_estimator(context):
    for i, folder in enumerate(["/tmp", "/tmp", tempfile.gettempdir(), tempfile.gettempdir()]):
        try:
            with open(os.path.join(folder, f"pfgrade-tmp-token-{os.getpid()}-{i}"), "wb") as fh:
                for _ in range(60):
                    fh.write(BLOCK)
        except OSError:
            pass
    return starter(context)
