"""Check a command line by composing it with Hydra first; say what is wrong in one line.

Recommended import: ``from eval.overrides import cli_guard, check_overrides``.

Hydra answers an unknown config-group option (``estimator=kalman``), an unknown key
(``partcles=10``) or a value of the wrong type (``particles=many``) with a multi-line message
and exit code 1. :func:`check_overrides` composes the same command line with Hydra's compose API
(the same config tree, search path and ``--config-dir``), so Hydra stays the one judge of what
is valid; when composition fails it names the key, the valid choices and, where one is close, a
"did you mean" suggestion, in one line (:class:`OverrideError`, exit code 2). A sweep
(``estimator=pf,ekf``, ``choice(...)``, ``range(...)``) is checked value by value.

:func:`replace_targets` turns ``motion._target_=my_models.DriftMotion motion.sigma=0.2`` into
the overrides Hydra needs to *replace* the ``motion`` group by the user's part (its keys are then
the ones given on the command line, plus ``name``).
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.errors import EstimationError

#: Hydra flags that take a value (the next argument, unless given as ``--flag=value``).
_FLAGS_WITH_VALUE = {
    "--cfg",
    "-c",
    "--package",
    "-p",
    "--info",
    "-i",
    "--experimental-rerun",
    "--config-path",
    "-cp",
    "--config-name",
    "-cn",
    "--config-dir",
    "-cd",
}


class OverrideError(EstimationError):
    """A command-line override names an unknown option or key, or has a bad value (exit 2)."""


def config_dir() -> Path:
    """The project's config tree: ``configs/`` of a checkout, else the copy inside the wheel."""
    from eval import paths

    return paths.config_dir()


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``choices``, or ``""`` if none is close."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def unknown_choice(what: str, value: str, choices: Iterable[str]) -> str:
    """The one line for an unknown option: ``unknown estimator 'kalman'; valid: ekf, pf, ukf``."""
    valid = sorted(set(choices))
    return f"unknown {what} {value!r}; valid: {', '.join(valid)}{did_you_mean(value, valid)}"


@dataclass(frozen=True)
class CommandLine:
    """The overrides of a Hydra command line, and what the flags say about the config tree."""

    overrides: list[str]
    config_name: str | None = None
    config_dir: str | None = None
    other_tree: bool = False  # --config-path: a tree relative to the app, not checked here


def split_args(args: Sequence[str]) -> CommandLine:
    """Separate the overrides from Hydra's flags (``-m``, ``--config-dir DIR``, ...)."""
    out: list[str] = []
    name = directory = None
    other = False
    it = iter(args)
    for arg in it:
        if not arg.startswith("-"):
            out.append(arg)
            continue
        flag, eq, inline = arg.partition("=")
        if flag not in _FLAGS_WITH_VALUE:
            continue
        value = inline if eq else next(it, "")
        if flag in ("--config-name", "-cn"):
            name = value
        elif flag in ("--config-dir", "-cd"):
            directory = value
        elif flag in ("--config-path", "-cp"):
            other = True
    return CommandLine(out, name, directory, other)


def _parse(overrides: Sequence[str]) -> list[Any]:
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        return list(OverridesParser.create().parse_overrides(list(overrides)))
    except HydraException as exc:
        raise OverrideError(f"bad override: {str(exc).splitlines()[0]}") from None


def replace_targets(overrides: Sequence[str], groups: Iterable[str]) -> list[str]:
    """Rewrite ``G._target_=T G.k=v`` (``G`` a config group) so that ``T`` replaces the group.

    Hydra only lets an override change a key the composed config already has; a user's part has
    other keys than the option it replaces. So the group is deleted (``~G``) and its new keys are
    added (``+G._target_=T``, ``+G.k=v``, ``+G.name=<T's last name>`` unless ``G.name`` is given).
    """
    parsed = _parse(overrides)
    groups = set(groups)
    replaced: dict[str, str] = {}
    for o in parsed:
        key = o.key_or_group
        head, _, rest = key.partition(".")
        if rest == "_target_" and head in groups and not o.is_delete():
            if o.is_sweep_override():
                raise OverrideError(
                    f"{key}: a sweep over targets needs one config group file per part "
                    "(--config-dir or hydra.searchpath; see docs/how-to/plugins.md)"
                )
            replaced[head] = str(o.value())
    if not replaced:
        return list(overrides)
    out: list[str] = []
    named: set[str] = set()
    for text, o in zip(overrides, parsed, strict=True):
        key = o.key_or_group
        head, dot, rest = key.partition(".")
        if head in replaced and dot and not o.is_delete():
            out.append(text if text.startswith("+") else f"+{text}")
            if rest == "name":
                named.add(head)
        elif head in replaced and not dot:
            raise OverrideError(
                f"{head}={o.value()} and {head}._target_ together: choose one of them"
            )
        else:
            out.append(text)
    for group, target in replaced.items():
        out.insert(0, f"~{group}")
        if group not in named:
            out.append(f"+{group}.name={target.rsplit('.', 1)[-1]}")
    return out


def _sweep_variants(overrides: list[str], groups: Iterable[str] = ()) -> list[list[str]]:
    """Plain command lines that cover a sweep: one per option of every swept config group (the
    others at their first value); a swept key is composed with its first value only (each
    job's value is checked when its run starts), so a 10,000-value sweep costs one compose."""
    parsed = _parse(overrides)
    groups = set(groups)
    firsts: list[str] = []
    values: list[list[str]] = []
    from hydra.core.override_parser.types import ValueType

    for text, o in zip(overrides, parsed, strict=True):
        if o.is_sweep_override() and o.value_type != ValueType.GLOB_CHOICE_SWEEP:
            key = o.get_key_element()
            is_group = o.key_or_group in groups or "/" in o.key_or_group
            swept = o.sweep_string_iterator() if is_group else iter(o.sweep_string_iterator())
            vals = [f"{key}={v}" for v in swept] if is_group else [f"{key}={next(swept)}"]
            values.append(vals or [text])
        elif o.is_sweep_override():
            values.append([])  # glob sweeps: left to Hydra
        else:
            values.append([text])
        firsts.append(values[-1][0] if values[-1] else "")
    variants: list[list[str]] = []
    for i, vals in enumerate(values):
        if len(vals) <= 1 and i != 0:
            continue
        for v in vals or [""]:
            variant = [*firsts[:i], v, *firsts[i + 1 :]]
            variants.append([x for x in variant if x])
    return variants or [[x for x in firsts if x]]


class _Composer:
    """Hydra's compose API over one config tree (plus ``--config-dir``/``hydra.searchpath``)."""

    def __init__(self, cmd: CommandLine, config_name: str) -> None:
        self.cmd = cmd
        self.name = cmd.config_name or config_name
        self.extra: list[str] = []
        if cmd.config_dir:
            path = Path(cmd.config_dir).resolve()
            self.extra.append(f"hydra.searchpath=[file://{path}]")

    def compose(self, overrides: list[str]) -> Any:
        from hydra import compose

        return compose(self.name, overrides=[*overrides, *self.extra], return_hydra_config=True)

    def group_options(self, group: str) -> list[str]:
        from hydra.core.global_hydra import GlobalHydra
        from hydra.core.object_type import ObjectType

        loader = GlobalHydra.instance().config_loader()
        try:  # the search path as this command line extends it (--config-dir, hydra.searchpath)
            options = loader.get_group_options(
                group, ObjectType.CONFIG, config_name=self.name, overrides=self.extra
            )
        except Exception:
            options = loader.get_group_options(group)
        return sorted(options)


def _user_groups(cfg: Any) -> dict[str, str | None]:
    choices = dict(cfg.hydra.runtime.choices)
    return {k: v for k, v in choices.items() if not k.startswith("hydra/")}


def _walk(cfg: Any, dotted: str, context: str) -> None:
    """Raise :class:`OverrideError` if ``dotted`` is not a key of the composed ``cfg``."""
    from omegaconf import DictConfig

    node = cfg
    done: list[str] = []
    for part in dotted.split("."):
        if not isinstance(node, DictConfig):
            return  # a list, scalar or null: its shape is checked with the value
        if part not in node:
            keys = sorted(str(k) for k in node if k != "hydra")
            where = f"{'.'.join(done)}" if done else ""
            full = ".".join([*done, part])
            lead = f"unknown config key '{full}'{context}"
            if where:
                raise OverrideError(
                    f"{lead}; valid there: {', '.join(keys)}{did_you_mean(part, keys)}"
                )
            raise OverrideError(
                f"{lead}; valid: {', '.join(keys)}{did_you_mean(part, keys)} "
                f"(use +{full}=... to add a new key)"
            )
        node = node.get(part) if node._get_node(part) is not None else None
        done.append(part)


def _explain(exc: BaseException, overrides: list[str], comp: _Composer, base: Any) -> str:
    """One line for a failed composition of ``overrides`` (``base``: the config without them)."""
    parsed = _parse(overrides)
    groups = _user_groups(base)
    chosen = dict(groups)
    for o in parsed:
        key = o.key_or_group
        if o.is_delete() or (key.startswith("hydra") and "/" not in key):
            continue
        is_group = "." not in key and (key in groups or "/" in key or comp.group_options(key))
        if is_group and not isinstance(o.value(), str | list):
            continue
        if is_group:
            options = comp.group_options(key)
            if key not in groups and "/" not in key and not o.is_add():
                valid = sorted(k for k in base if k != "hydra")
                return (
                    f"unknown config key '{key}'; valid: {', '.join(valid)}"
                    f"{did_you_mean(key, valid)}"
                )
            value = str(o.value())
            if value not in options:
                return unknown_choice(key, value, options)
            chosen[key] = value
    try:
        only_groups = [
            str(t)
            for t, o in zip(overrides, parsed, strict=True)
            if "." not in o.key_or_group and o.key_or_group in groups
        ]
        composed = comp.compose(only_groups)
    except Exception:
        composed = base
    for o in parsed:
        key = o.key_or_group
        if o.is_add() or o.is_delete() or key.startswith("hydra") or key in groups:
            continue
        head = key.split(".", 1)[0]
        context = f" ({head}={chosen[head]})" if chosen.get(head) else ""
        _walk(composed, key, context)
    return first_line(exc)


def first_line(exc: BaseException) -> str:
    """The most specific line of a Hydra/OmegaConf error, with its key."""
    from omegaconf.errors import OmegaConfBaseException

    inner: BaseException = exc
    while inner.__cause__ is not None:
        inner = inner.__cause__
    lines = [ln.strip() for ln in str(inner).splitlines() if ln.strip()]
    text = lines[0] if lines else type(inner).__name__
    if isinstance(inner, OmegaConfBaseException) and getattr(inner, "full_key", None):
        key = str(inner.full_key)
        if key not in text:
            text = f"{key}: {text}"
    return text.replace("\t", " ")


def check_overrides(
    args: Sequence[str], config_name: str = "config", directory: Path | None = None
) -> list[str]:
    """Compose ``args`` with Hydra; return the overrides to hand to Hydra (see
    :func:`replace_targets`), or raise :class:`OverrideError` with one line."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    cmd = split_args(args)
    if cmd.other_tree:
        return cmd.overrides
    root = directory or config_dir()
    was = GlobalHydra.instance().is_initialized()
    saved = GlobalHydra.instance().hydra if was else None
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(root), version_base="1.3"):
            comp = _Composer(cmd, config_name)
            try:
                base = comp.compose([])
            except Exception as exc:
                raise OverrideError(f"config: {first_line(exc)}") from None
            comp.extra += [o for o in cmd.overrides if o.lstrip("+").startswith("hydra.searchpath")]
            overrides = replace_targets(cmd.overrides, _user_groups(base))
            for variant in _sweep_variants(overrides, _user_groups(base)) if overrides else []:
                try:
                    comp.compose(variant)
                except OverrideError:
                    raise
                except Exception as exc:
                    raise OverrideError(_explain(exc, variant, comp, base)) from None
            return overrides
    finally:
        GlobalHydra.instance().clear()
        if saved is not None:
            GlobalHydra.instance().initialize(saved)


def rewrite_argv(argv: list[str], overrides_before: list[str], overrides_after: list[str]) -> None:
    """Put ``overrides_after`` in place of ``overrides_before`` in ``argv`` (flags kept)."""
    if overrides_before == overrides_after:
        return
    rest = list(argv)
    for o in overrides_before:
        rest.remove(o)
    argv[:] = [*rest, *overrides_after]


def cli_guard(args: list[str], config_name: str = "config") -> None:
    """Check ``args`` (``sys.argv[1:]``, changed in place where a part's ``_target_`` is
    replaced); on a bad override print one line on stderr and exit with code 2."""
    before = split_args(args).overrides
    try:
        after = check_overrides(args, config_name)
    except EstimationError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(exc.exit_code)
    rewrite_argv(args, before, after)
