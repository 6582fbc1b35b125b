"""Reference pages generated from the configs and the apps, so they cannot drift from the code.

``python -m eval.docsgen OUT_DIR`` writes the pages as Markdown files; the documentation build
(``mkdocs build``) calls :func:`pages` through ``scripts/mkdocs_hooks.py`` and adds them to the
site without writing them into ``docs/``.

Every key of every config file is listed with its default (read with PyYAML) and its meaning,
the comment written beside the key (``key: value  # meaning``) or on the lines just above it.
A file's leading comment block describes the option as a whole. :func:`undocumented_keys`
lists the keys that have no comment; a test requires it to be empty.

Recommended import: ``from eval.docsgen import pages, undocumented_keys``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

#: The repository root (the parent of ``eval/``).
ROOT = Path(__file__).resolve().parent.parent

#: Groups that are not parts of an estimation run: Hydra's own, and the rubrics of eval.grade.
NOT_RUN_GROUPS = ("hydra", "grading")

#: Keys that select an option rather than configure it.
SELECTOR_KEYS = ("name", "kind", "_target_", "defaults")

_KEY = re.compile(r"^(?P<indent>\s*)(?P<key>[A-Za-z_][\w\-]*)\s*:(?P<rest>.*)$")


def config_dir() -> Path:
    """The folder Hydra composes the apps' configs from."""
    for candidate in (ROOT / "eval" / "configs", ROOT / "configs"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"no config.yaml under {ROOT}")


@dataclass
class ConfigDoc:
    """One config file: its description, its keys' defaults and their meanings."""

    path: Path
    doc: str
    values: dict[str, Any]
    key_docs: dict[str, str] = field(default_factory=dict)
    package_global: bool = False


def _strip_comment(text: str) -> tuple[str, str]:
    """Split ``value  # comment`` (a ``#`` inside quotes is kept in the value)."""
    quote = ""
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or text[i - 1].isspace()):
            return text[:i].rstrip(), text[i + 1 :].strip()
    return text.rstrip(), ""


def parse_config(path: Path) -> ConfigDoc:
    """Read one YAML config with its comments.

    The leading comment block (before the first key) is the file's description; a key's
    meaning is its inline comment, else the comment lines directly above it (no blank line in
    between), else nothing.
    """
    lines = path.read_text(encoding="utf-8").splitlines()
    header: list[str] = []
    pending: list[str] = []
    package_global = False
    key_docs: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    in_header = True
    for raw in lines:
        stripped = raw.strip()
        if stripped.startswith("# @package"):
            package_global = "_global_" in stripped
            continue
        if stripped.startswith("#"):
            if in_header:
                header.append(stripped[1:].removeprefix(" ").rstrip())
            else:
                pending.append(stripped.lstrip("#").strip())
            continue
        if not stripped:
            if not in_header:
                pending = []
            continue
        in_header = False
        if stripped.startswith("-"):  # a list item (defaults list, rubric tests)
            pending = []
            continue
        match = _KEY.match(raw)
        if not match:
            pending = []
            continue
        indent = len(match["indent"])
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, match["key"]))
        dotted = ".".join(k for _, k in stack)
        _, inline = _strip_comment(match["rest"])
        text = " ".join([*pending, inline]).strip() if inline else " ".join(pending).strip()
        if text:
            key_docs[dotted] = text
        pending = []
    values = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    return ConfigDoc(
        path=path,
        doc=_render_header(header),
        values=values if isinstance(values, dict) else {},
        key_docs=key_docs,
        package_global=package_global,
    )


def _render_header(lines: list[str]) -> str:
    """Comment lines as Markdown: indented lines (examples) become a code block."""
    out: list[str] = []
    prose: list[str] = []
    code: list[str] = []
    for line in [*lines, ""]:
        if line.startswith("  ") and line.strip():
            if prose:
                out.append(" ".join(prose))
                prose = []
            code.append(line.strip())
            continue
        if code:
            out.append("```sh\n" + "\n".join(code) + "\n```")
            code = []
        if line.strip():
            prose.append(line.strip())
    if prose:
        out.append(" ".join(prose))
    return "\n\n".join(out).strip()


def flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted keys of a nested mapping (lists stay values)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(flatten(value, f"{dotted}."))
        else:
            out[dotted] = value
    return out


def _yaml_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    if isinstance(value, int | float):
        return repr(value)
    return yaml.safe_dump(value, default_flow_style=True, width=1000).strip()


def _documented_keys(cfg: ConfigDoc, skip_top: tuple[str, ...] = ()) -> list[tuple[str, Any]]:
    keys = []
    for key, value in flatten(cfg.values).items():
        top = key.split(".", 1)[0]
        if top in SELECTOR_KEYS or top in skip_top:
            continue
        keys.append((key, value))
    return keys


def _doc_for(cfg: ConfigDoc, key: str) -> str:
    """A key's meaning; a nested key falls back to its parent's comment."""
    parts = key.split(".")
    for n in range(len(parts), 0, -1):
        text = cfg.key_docs.get(".".join(parts[:n]))
        if text:
            return text if n == len(parts) else f"(part of `{'.'.join(parts[:n])}`) {text}"
    return ""


def groups(root: Path | None = None) -> dict[str, list[Path]]:
    """Every config group of the run app and its option files, sorted."""
    root = root or config_dir()
    found: dict[str, list[Path]] = {}
    for sub in sorted(p for p in root.iterdir() if p.is_dir()):
        if sub.name in NOT_RUN_GROUPS:
            continue
        files = sorted(sub.glob("*.yaml"))
        if files:
            found[sub.name] = files
    return found


def primary_defaults(root: Path | None = None) -> dict[str, str | None]:
    """The option of each group that ``config.yaml``'s defaults list selects."""
    root = root or config_dir()
    cfg = yaml.safe_load((root / "config.yaml").read_text(encoding="utf-8"))
    chosen: dict[str, str | None] = {}
    for item in cfg.get("defaults", []):
        if isinstance(item, dict):
            for key, value in item.items():
                chosen[str(key).split("@")[0].removeprefix("override ")] = value
    return chosen


def undocumented_keys(root: Path | None = None) -> list[str]:
    """``file: key`` for every config key without a comment saying what it means."""
    root = root or config_dir()
    missing = []
    files = [root / "config.yaml", root / "grade.yaml"]
    for paths in groups(root).values():
        files.extend(paths)
    for path in files:
        cfg = parse_config(path)
        if not cfg.doc:
            missing.append(f"{path.relative_to(root)}: (no description)")
        for key, _ in _documented_keys(cfg, skip_top=("hydra",)):
            if cfg.package_global:
                continue  # a preset's values are documented by the keys they set
            if not _doc_for(cfg, key):
                missing.append(f"{path.relative_to(root)}: {key}")
    return missing


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def _key_table(cfg: ConfigDoc, prefix: str, skip_top: tuple[str, ...] = ()) -> list[str]:
    rows = _documented_keys(cfg, skip_top)
    if not rows:
        return ["No keys to set."]
    out = ["| key | default | meaning |", "| --- | --- | --- |"]
    for key, value in rows:
        shown = _escape(_yaml_value(value))
        out.append(f"| `{prefix}{key}` | `{shown}` | {_escape(_doc_for(cfg, key))} |")
    return out


def configs_page(root: Path | None = None) -> str:
    """The Markdown reference of every group, option and key of ``python -m eval``."""
    root = root or config_dir()
    main = parse_config(root / "config.yaml")
    chosen = primary_defaults(root)
    lines = [
        "# Configuration reference",
        "",
        "<!-- Generated by `python -m eval.docsgen` from the config files; do not edit. -->",
        "",
        "Every part of a `python -m eval` run is a config group: choose an option with",
        "`group=option` and set its keys with `group.key=value`. This page is generated from",
        "the config files at every documentation build, so it lists exactly what the code reads.",
        "Defaults are the values in the files; `???` means the key must be set.",
        "",
        "## Top-level keys",
        "",
        main.doc,
        "",
        *_key_table(main, "", skip_top=("hydra",)),
        "",
        "Hydra's own keys (`hydra.run.dir`, `hydra.sweep.dir`, `hydra/launcher=...`) are",
        "described in [Sweeps](../tutorial/sweep.md) and Hydra's documentation.",
        "",
    ]
    for group, paths in groups(root).items():
        default = chosen.get(group)
        lines += [f"## `{group}`", ""]
        names = ", ".join(f"`{p.stem}`" for p in paths)
        lines += [f"Options: {names}. Default: `{default if default else 'none'}`.", ""]
        for path in paths:
            cfg = parse_config(path)
            lines += [f"### `{group}={path.stem}`", "", cfg.doc or "", ""]
            if cfg.package_global:
                lines += _preset_lines(cfg)
            else:
                lines += _key_table(cfg, f"{group}.")
            lines.append("")
    launcher_dir = root / "hydra" / "launcher"
    if launcher_dir.is_dir():
        lines += ["## `hydra/launcher`", ""]
        lines += [
            "Besides Hydra's `basic` launcher (the default) and the installed plugins'",
            "`joblib`, `submitit_local` and `submitit_slurm`, this project ships:",
            "",
        ]
        for path in sorted(launcher_dir.glob("*.yaml")):
            cfg = parse_config(path)
            lines += [f"### `hydra/launcher={path.stem}`", "", cfg.doc, ""]
            lines += _key_table(cfg, "hydra.launcher.")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _preset_lines(cfg: ConfigDoc) -> list[str]:
    out = ["| sets | to |", "| --- | --- |"]
    for item in cfg.values.get("defaults", []):
        if isinstance(item, dict):
            for key, value in item.items():
                group = str(key).removeprefix("override ").lstrip("/")
                out.append(f"| `{group}=` | `{value}` |")
    for key, value in flatten({k: v for k, v in cfg.values.items() if k != "defaults"}).items():
        out.append(f"| `{key}` | `{_escape(_yaml_value(value))}` |")
    return out


def grade_keys_page(root: Path | None = None) -> str:
    """The Markdown reference of ``python -m eval.grade``'s keys."""
    root = root or config_dir()
    cfg = parse_config(root / "grade.yaml")
    rubrics = sorted((root / "grading").glob("*.yaml"))
    lines = [
        "# Grading keys",
        "",
        "<!-- Generated by `python -m eval.docsgen` from configs/grade.yaml; do not edit. -->",
        "",
        cfg.doc,
        "",
        *_key_table(cfg, "", skip_top=("hydra",)),
        "",
        "Rubrics shipped in `configs/grading/` (`rubric=NAME`):",
        "",
    ]
    for path in rubrics:
        rubric = parse_config(path)
        lines.append(f"- `{path.stem}`: {rubric.doc}")
    return "\n".join(lines).rstrip() + "\n"


#: The apps whose ``--help`` the reference shows, in order.
APPS = ("eval", "eval.grade", "eval.report", "eval.bench")


def app_help(module: str) -> str:
    """The ``--help`` text of ``python -m MODULE`` (run in a child process)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.setdefault("MPLBACKEND", "Agg")
    done = subprocess.run(
        [sys.executable, "-m", module, "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=120,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"python -m {module} --help exited {done.returncode}: {done.stderr}")
    return done.stdout.rstrip()


def apps_page() -> str:
    """The Markdown reference of every app: its ``--help`` as the app prints it."""
    lines = [
        "# Command-line apps",
        "",
        "<!-- Generated by `python -m eval.docsgen` from each app's --help; do not edit. -->",
        "",
        "Each section is the app's own `--help` output, captured at documentation build time.",
        "Exit codes are the same for every app: see [Exit codes](exit-codes.md).",
        "",
    ]
    for module in APPS:
        lines += [f"## `python -m {module}`", "", "```text", app_help(module), "```", ""]
    return "\n".join(lines).rstrip() + "\n"


def pages(with_apps: bool = True) -> dict[str, str]:
    """Generated pages by their path under ``docs/``."""
    out = {
        "reference/configs.md": configs_page(),
        "reference/grade-keys.md": grade_keys_page(),
    }
    if with_apps:
        out["reference/apps.md"] = apps_page()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m eval.docsgen",
        description="Write the generated reference pages (configs, apps) as Markdown files.",
    )
    parser.add_argument("out_dir", type=Path, help="folder to write reference/*.md into")
    parser.add_argument("--no-apps", action="store_true", help="skip the apps' --help pages")
    args = parser.parse_args(argv)
    for rel, text in pages(with_apps=not args.no_apps).items():
        target = args.out_dir / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        print(target)
    missing = undocumented_keys()
    if missing:
        print("undocumented config keys:\n  " + "\n  ".join(missing), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
