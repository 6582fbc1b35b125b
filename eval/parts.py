"""Build a part (dataset, model, estimator, resampler, ...) from its config node with ``_target_``.

Recommended import: ``from eval import parts``.

Every config group option names its part with Hydra's ``_target_`` (a class or function,
``module.name``) and lists the part's parameters beside it::

    # configs/motion/seed.yaml
    _target_: models.motion.SeedMotion
    name: seed            # the label of the part in metrics, reports and run directories
    sigma_yaw: 0.024
    mean_speed: null      # null: supplied by the run (eq. 2 from the dataset)

:func:`build` instantiates the node with :func:`hydra.utils.instantiate` (as a partial) and
completes the call with what only the run knows, by parameter name (the ``context``): a
measurement model that takes ``state_space`` gets the motion model's, one that takes
``landmark`` gets the dataset's first landmark when its config leaves it ``null``, an estimator
gets ``motion``, ``measurement``, ``num_particles``... (see docs/how-to/plugins.md for the
table). The target's signature is the schema: an unknown key, a value of the wrong type for the
annotation or a ``Literal`` choice outside its values is one :class:`~eval.wiring.ConfigError`
line naming the key, the valid keys or choices and a "did you mean" suggestion; the part's own
constructor checks the values. A node whose ``_target_`` is ``null`` builds nothing (``None``).

A node without ``_target_`` (a plain dict such as ``{"name": "systematic"}``, as the Python API
and tests write them) takes the target and the defaults of the config group option of that name.
"""

from __future__ import annotations

import functools
import inspect
import types
import typing
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import yaml

from datasets.types import DatasetError
from models.errors import EstimationError

#: Keys of a node that label the part and are not passed to its target.
LABEL_KEYS = ("name",)
#: Hydra's own keys of a node.
HYDRA_KEYS = ("_target_", "_partial_", "_recursive_", "_convert_", "_args_")
_MISSING = object()


class ConfigError(EstimationError):
    """A part's config is invalid (exit code 2)."""


@cache
def group_options(group: str) -> dict[str, dict[str, Any]]:
    """``{option: node}`` of the project's config group ``group`` (``configs/<group>/*.yaml``)."""
    from eval import paths

    folder = paths.config_dir() / group
    out: dict[str, dict[str, Any]] = {}
    for path in sorted(Path(folder).glob("*.yaml")):
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue
        if isinstance(doc, dict) and "_target_" in doc:
            out[path.stem] = {k: v for k, v in doc.items() if k != "defaults"}
    return out


def _option_node(group: str, node: Mapping[str, Any], section: str) -> dict[str, Any]:
    """``node`` completed from the option of its ``name`` when it has no ``_target_``."""
    if "_target_" in node:
        return dict(node)
    options = group_options(group)
    name = node.get("name", node.get("kind"))
    if not isinstance(name, str):
        raise ConfigError(f"{section}: missing '_target_' or 'name' (got name {name!r})")
    by_name = {str(v.get("name", v.get("kind", k))): k for k, v in options.items()}
    key = name if name in options else by_name.get(str(name))
    if key is None:
        from eval.overrides import unknown_choice

        raise ConfigError(unknown_choice(section, str(name), options))
    return {**options[key], **node}


def resolve(target: Any, section: str) -> Callable[..., Any]:
    """The callable a ``_target_`` names (a one-line error if it cannot be imported)."""
    if callable(target):
        return typing.cast(Callable[..., Any], target)
    from hydra.utils import get_object

    try:
        obj = get_object(str(target))
    except Exception as exc:
        cause = exc.__cause__ or exc
        why = str(cause).splitlines()[0] if str(cause) else type(cause).__name__
        raise ConfigError(f"{section}._target_: cannot import {target!r} ({why})") from None
    if not callable(obj):
        raise ConfigError(f"{section}._target_: {target!r} is not a class or function")
    return typing.cast(Callable[..., Any], obj)


def _memo(compute: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """``compute(fn)`` remembered per ``fn`` (a sweep's batch builds the same parts hundreds of
    times; ``inspect.signature`` and ``get_type_hints`` are most of a part's build time), for
    classes and plain functions."""
    memo: dict[Any, Any] = {}

    @functools.wraps(compute)
    def wrapper(fn: Any) -> Any:
        if not isinstance(fn, type | types.FunctionType):  # a partial, a bound method...: each
            return compute(fn)  # is a new object, and keeping them would grow without bound
        try:
            return memo[fn]
        except KeyError:
            memo[fn] = value = compute(fn)
            return value

    return wrapper


@_memo
def signature_params(fn: Callable[..., Any]) -> tuple[dict[str, inspect.Parameter], bool]:
    """The keyword parameters of ``fn`` (a class: its ``__init__``) and whether it takes
    ``**kwargs``."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return {}, True
    params = {
        n: p
        for n, p in sig.parameters.items()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and not n.startswith("_")
    }
    var_kw = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    return params, var_kw


@_memo
def _hints(fn: Callable[..., Any]) -> dict[str, Any]:
    try:
        target = fn.__init__ if isinstance(fn, type) else fn  # type: ignore[misc]
        hints = typing.get_type_hints(target)
        if isinstance(fn, type) and not hints:
            hints = typing.get_type_hints(fn)
        return hints
    except Exception:
        return {}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _type_name(ann: Any) -> str:
    origin = typing.get_origin(ann)
    if origin in (typing.Union, types.UnionType):
        names = [_type_name(a) for a in typing.get_args(ann) if a is not type(None)]
        if type(None) in typing.get_args(ann):
            names.append("null")
        return " or ".join(names)
    if ann is float:
        return "a number"
    if ann is int:
        return "an integer"
    if ann is bool:
        return "true or false"
    if ann is str:
        return "a string"
    if origin is tuple:
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            return "a list"
        return f"a list of {len(args)}"
    if origin is typing.Literal:
        return "one of " + ", ".join(map(repr, typing.get_args(ann)))
    return getattr(ann, "__name__", str(ann))


def _conforms(value: Any, ann: Any) -> bool | None:
    """Whether ``value`` fits ``ann`` (``None``: the annotation is not checked here)."""
    origin = typing.get_origin(ann)
    if ann is Any:
        return True
    if origin in (typing.Union, types.UnionType):
        results = [_conforms(value, a) for a in typing.get_args(ann)]
        if any(r is True for r in results):
            return True
        return None if any(r is None for r in results) else False
    if ann is type(None):
        return value is None
    if ann is float:
        return _is_number(value)
    if ann is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if ann is bool:
        return isinstance(value, bool)
    if ann is str:
        return isinstance(value, str)
    if origin is typing.Literal:
        return value in typing.get_args(ann)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            return False
        args = typing.get_args(ann)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = [_conforms(v, args[0]) for v in value]
        elif len(args) != len(value):
            return False
        else:
            inner = [_conforms(v, a) for v, a in zip(value, args, strict=True)]
        return not any(r is False for r in inner)
    return None


def _literal_choices(ann: Any) -> tuple[Any, ...]:
    if typing.get_origin(ann) is typing.Literal:
        return typing.get_args(ann)
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        return tuple(c for a in typing.get_args(ann) for c in _literal_choices(a))
    return ()


def check_params(
    fn: Callable[..., Any], params: Mapping[str, Any], section: str, supplied: set[str]
) -> None:
    """Unknown keys and wrong types of ``params`` for ``fn``'s signature: one line each."""
    from eval.overrides import did_you_mean

    accepted, var_kw = signature_params(fn)
    valid = sorted(set(accepted) - supplied)
    if not var_kw:
        for key in params:
            if key not in accepted:
                raise ConfigError(
                    f"{section}: unknown key '{key}'; valid: {', '.join(valid) or 'none'}"
                    f"{did_you_mean(key, valid)}"
                )
    hints = _hints(fn)
    for key, value in params.items():
        ann = hints.get(key)
        if ann is None or (value is None and key in supplied):
            continue
        if _conforms(value, ann) is False:
            choices = _literal_choices(ann)
            if choices and isinstance(value, str):
                names = [str(c) for c in choices]
                raise ConfigError(
                    f"{section}.{key}: unknown option {value!r}; valid: {', '.join(names)}"
                    f"{did_you_mean(value, names)}"
                )
            raise ConfigError(f"{section}.{key} must be {_type_name(ann)}, got {value!r}")


def _tuples(value: Any) -> Any:
    """YAML lists as tuples (parts are frozen dataclasses; their sequences are tuples), and
    OmegaConf containers as plain ones."""
    if type(value).__module__.startswith("omegaconf"):
        from omegaconf import OmegaConf

        value = OmegaConf.to_container(value, resolve=True)
    if isinstance(value, list | tuple):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value


def label(node: Mapping[str, Any] | None) -> str | None:
    """The part's name in metrics and reports (``name``, else its target's last name)."""
    if node is None:
        return None
    for key in (*LABEL_KEYS, "kind"):
        if node.get(key) is not None:
            return str(node[key])
    target = node.get("_target_")
    return None if target is None else str(target).rsplit(".", 1)[-1]


def _target_of(group: str, node: Mapping[str, Any] | None) -> Any:
    if node is None:
        return None
    if "_target_" in node:
        return node["_target_"]
    return _option_node(group, node, group).get("_target_")


def prepare(
    group: str, node: Mapping[str, Any] | None, section: str | None = None
) -> tuple[Callable[..., Any] | None, dict[str, Any]]:
    """The target of ``node`` and its parameters, checked against the target's signature
    (``None`` target: the node builds nothing)."""
    section = section or group
    if node is None:
        return None, {}
    if not isinstance(node, Mapping):
        raise ConfigError(f"{section}: expected a config group, got {node!r}")
    full = _option_node(group, node, section)
    target = full.get("_target_")
    params = {k: v for k, v in full.items() if k not in HYDRA_KEYS and k not in LABEL_KEYS}
    if target is None:
        if params:
            raise ConfigError(f"{section}: unknown key(s) {sorted(params)}; valid: none")
        return None, {}
    return resolve(target, section), params


def build(
    group: str,
    node: Mapping[str, Any] | None,
    context: Mapping[str, Callable[[], Any]] | None = None,
    section: str | None = None,
) -> Any:
    """Instantiate the part of ``node`` (see the module docstring).

    ``context`` maps parameter names to zero-argument functions giving the value the run
    supplies; one is called only when the target takes that parameter and the config leaves it
    unset or ``null``.
    """
    from hydra.utils import instantiate

    section = section or group
    fn, params = prepare(group, node, section)
    if fn is None:
        return None
    context = context or {}
    accepted, _ = signature_params(fn)
    supplied = {k for k in context if k in accepted}
    check_params(fn, params, section, supplied)
    extra: dict[str, Any] = {}
    for key in supplied:
        if params.get(key) is None:
            params.pop(key, None)
            extra[key] = context[key]()
    target = _target_of(group, node)
    try:
        if isinstance(target, str) and _nested_target(params):
            # Hydra's instantiate, as a partial completed below: it builds the nested parts
            partial = instantiate({"_target_": target, **params}, _partial_=True, _convert_="all")
            call = functools.partial(partial.func, *partial.args, **_tuples(partial.keywords))
        else:
            # a flat node (no nested ``_target_``), or a callable put in the node by Python
            # code: what instantiate(_partial_=True, _convert_="all") would build, without its
            # round trip through OmegaConf (most of a batched run's set-up time)
            call = functools.partial(fn, **_tuples(params))
        return call(**extra)
    except DatasetError:
        raise  # a problem with the data file, which names itself
    except (EstimationError, TypeError, ValueError) as exc:
        raise ConfigError(_in_section(section, exc)) from None


def _nested_target(value: Any) -> bool:
    """Whether ``value`` holds a node with a ``_target_`` at any depth."""
    if isinstance(value, Mapping):
        return "_target_" in value or any(_nested_target(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(_nested_target(v) for v in value)
    return False


def _in_section(section: str, exc: BaseException) -> str:
    """The first line of ``exc``, prefixed with ``section`` unless it already names it."""
    text = (str(exc).splitlines() or [type(exc).__name__])[0]
    return (
        text
        if text.startswith((f"{section}.", f"{section}:", f"{section} "))
        else (f"{section}: {text}")
    )


def function(group: str, node: Mapping[str, Any] | None, section: str | None = None) -> Any:
    """A function part (a resampler, an extractor) with its configured options bound.

    The target itself when the node has no options (so a compiled kernel can recognise it), a
    :func:`functools.partial` of it otherwise.
    """
    section = section or group
    fn, params = prepare(group, node, section)
    if fn is None:
        raise ConfigError(f"{section}: _target_ must name a function")
    accepted, _ = signature_params(fn)
    keyword_only = {
        n for n, p in accepted.items() if p.kind is p.KEYWORD_ONLY or p.default is not p.empty
    }
    positional = [n for n, p in accepted.items() if p.kind is p.POSITIONAL_OR_KEYWORD]
    opts = {k: v for k, v in params.items() if k not in positional or k in keyword_only}
    check_params(fn, opts, section, set(positional) - set(opts))
    return functools.partial(fn, **_tuples(opts)) if opts else fn


def part_kind(fn: Any) -> str | None:
    """The sensor suite (``Episode.kind``) a model is written for: its ``episode_kind``."""
    kind = getattr(fn, "episode_kind", None)
    return kind if isinstance(kind, str) else None
