"""Check the command line's overrides against the config tree before Hydra composes it.

Recommended import: ``from eval.overrides import check_overrides``.

Hydra rejects an unknown config-group option (``estimator=foo``) or an unknown key
(``partcles=10``) itself, with a multi-line message and exit code 1. This module checks the
same things first, with the project's conventions: one line naming what is wrong and listing
the valid choices, :class:`~eval.wiring.ConfigError`, exit code 2. Sweeps (``estimator=pf,ekf``,
``choice(...)``, ``range(...)``) are checked value by value; glob sweeps, deletions (``~key``),
additions (``+key=...``), ``hydra.*`` keys and custom ``--config-dir``/``--config-path``/
``--config-name`` are left to Hydra.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

import yaml

from models.errors import EstimationError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

#: Hydra flags that take a value (the next argument, unless given as ``--flag=value``).
_FLAGS_WITH_VALUE = {"--cfg", "-c", "--package", "-p", "--info", "-i", "--experimental-rerun"}
#: Flags that point Hydra at another config tree: then nothing here is checked.
_OTHER_TREE = {"--config-path", "-cp", "--config-name", "-cn", "--config-dir", "-cd"}


class OverrideError(EstimationError):
    """A command-line override names an unknown config group option or key (exit code 2)."""


@cache
def _load(path: Path) -> dict[str, Any]:
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return {}
    return doc if isinstance(doc, dict) else {}


def group_options(config_dir: Path = CONFIG_DIR) -> dict[str, list[str]]:
    """``{group: [option, ...]}`` for every config group folder."""
    return {
        d.name: sorted(p.stem for p in d.glob("*.yaml"))
        for d in sorted(config_dir.iterdir())
        if d.is_dir() and any(d.glob("*.yaml"))
    }


def _defaults(doc: dict[str, Any]) -> dict[str, str]:
    """``{group: option}`` of a defaults list (``override /group`` entries included)."""
    out: dict[str, str] = {}
    for item in doc.get("defaults", []) or []:
        if isinstance(item, dict):
            for k, v in item.items():
                if v is not None:
                    out[str(k).removeprefix("override ").strip("/")] = str(v)
    return out


def _split_args(args: list[str]) -> list[str] | None:
    """The overrides among ``args`` (flags dropped); ``None`` if another config tree is used."""
    out: list[str] = []
    skip = False
    for arg in args:
        if skip:
            skip = False
            continue
        flag = arg.split("=", 1)[0]
        if flag in _OTHER_TREE:
            return None
        if arg.startswith("-"):
            skip = flag in _FLAGS_WITH_VALUE and "=" not in arg
            continue
        out.append(arg)
    return out


def _check_key(doc: Any, key: str, parts: list[str], context: str) -> None:
    node = doc
    for part in parts:
        if not isinstance(node, dict):
            return  # a null, list or scalar default: the value's shape is checked later
        if part not in node:
            valid = ", ".join(sorted(str(k) for k in node if k != "defaults"))
            raise OverrideError(f"unknown config key '{key}'{context}; valid there: {valid}")
        node = node[part]


def check_overrides(args: list[str], config_dir: Path = CONFIG_DIR) -> None:
    """Raise :class:`OverrideError` for an unknown group option or key among ``args``."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ValueType
    from hydra.errors import HydraException

    overrides_text = _split_args(args)
    if overrides_text is None:
        return
    try:
        parsed = OverridesParser.create().parse_overrides(overrides_text)
    except HydraException as exc:
        raise OverrideError(f"bad override: {str(exc).splitlines()[0]}") from None
    groups = group_options(config_dir)
    chosen: dict[str, list[str]] = {
        k: [v] for k, v in _defaults(_load(config_dir / "config.yaml")).items()
    }
    explicit: set[str] = set()
    later: list[tuple[str, Any]] = []
    for o in parsed:
        key = o.key_or_group
        if key.startswith("hydra") or o.is_delete() or o.is_add() or "/" in key:
            continue
        if key in groups:
            if o.is_sweep_override():
                if o.value_type == ValueType.GLOB_CHOICE_SWEEP:
                    continue
                values = [str(v) for v in o.sweep_string_iterator()]
            else:
                value = o.value()
                if not isinstance(value, str):
                    continue  # null or a dict: Hydra's own message is clear enough
                values = [value]
            for v in values:
                if v not in groups[key]:
                    raise OverrideError(f"unknown {key} {v!r}; valid: {', '.join(groups[key])}")
            chosen[key] = values
            explicit.add(key)
        else:
            later.append((key, o))
    # A chosen option may itself override other groups' choices (experiment presets do).
    for group, options in list(chosen.items()):
        for option in options:
            for g, v in _defaults(_load(config_dir / group / f"{option}.yaml")).items():
                if g in groups and g not in explicit:
                    chosen[g] = [v]
    primary = _load(config_dir / "config.yaml")
    top_keys = sorted({*groups, *(k for k in primary if k not in ("defaults", "hydra"))})
    for key, _ in later:
        head, *rest = key.split(".")
        if head in groups:
            for option in chosen.get(head, []):
                doc = _load(config_dir / head / f"{option}.yaml")
                _check_key(doc, key, rest, f" ({head}={option})")
        elif head in primary and head not in ("defaults", "hydra"):
            _check_key(primary[head], key, rest, "")
        else:
            raise OverrideError(
                f"unknown config key '{head}'; valid: {', '.join(top_keys)} "
                f"(use +{key}=... to add a new key)"
            )


def cli_guard(args: list[str]) -> None:
    """Check ``args`` and exit with code 2 and one line on stderr if an override is bad."""
    import sys

    try:
        check_overrides(args)
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
