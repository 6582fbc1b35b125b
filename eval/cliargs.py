"""``argparse`` with the project's error convention: one line on stderr, exit code 2.

Recommended import: ``from eval.cliargs import ArgumentParser``.

The standard parser prints its usage and then the error (two or more lines); this one prints
``error: <what>`` and, for an unknown option, the valid ones and a "did you mean" suggestion.
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any, NoReturn


class ArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line (exit code 2); options
    are not abbreviated (``--size`` is an unknown option, with ``--sizes`` suggested)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        from eval.overrides import did_you_mean

        options = sorted(s for a in self._actions for s in a.option_strings if s.startswith("--"))
        unknown = re.match(r"unrecognized arguments: (.*)", message)
        if unknown:
            first = unknown.group(1).split()[0]
            flag = first.split("=", 1)[0]
            if flag.startswith("-"):
                message = (
                    f"unknown option {flag!r}; valid: {', '.join(options)}"
                    f"{did_you_mean(flag, options)}"
                )
            else:
                usage = self.format_usage().strip().removeprefix("usage: ")
                message = f"unexpected argument {first!r} (usage: {usage})"
        print(f"error: {self.prog}: {message}".replace("\n", " "), file=sys.stderr)
        sys.exit(2)
