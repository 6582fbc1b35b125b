"""MkDocs hooks: add the generated reference pages (configs, apps) to the site.

The pages come from :func:`eval.docsgen.pages`, built from the config files and the apps'
``--help`` at every build, so they cannot drift from the code. Nothing is written into docs/.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def on_files(files: Any, config: Any) -> Any:
    from mkdocs.structure.files import File

    from eval.docsgen import pages

    for rel, text in pages().items():
        existing = files.get_file_from_path(rel)
        if existing is not None:
            files.remove(existing)
        files.append(File.generated(config, rel, content=text))
    return files
