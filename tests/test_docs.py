"""The documentation's commands run as written, and its generated reference covers every key.

A fenced block preceded by an HTML comment ``<!-- tested ... -->`` is run by these tests, the
blocks of one page in order, in one temporary folder (with ``datasets/`` and ``templates/``
of the repository linked into it, as in a checkout):

* ``<!-- tested -->``: run the block (``sh``: bash with ``-e``; ``python``: the interpreter);
  it must exit with 0;
* ``expect "TEXT"``: its output must contain TEXT;
* ``"A" => "B"``: replace A by B before running (smaller sizes for the test suite; the page
  shows the real command);
* ``file NAME``: write the block's content to NAME instead of running it.

Every ``sh`` block of the tutorial must be tested, so a tutorial command cannot rot, unless it
says why not (``<!-- untested: installs the project -->``).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"

_MARKER = re.compile(r"^<!--\s*tested(?P<args>.*?)-->\s*$")
_EXEMPT = re.compile(r"^<!--\s*untested:\s*(?P<why>.+?)\s*-->\s*$")
_FENCE = re.compile(r"^```(?P<lang>[\w-]*)")
_REPLACE = re.compile(r'"([^"]*)"\s*=>\s*"([^"]*)"')
_EXPECT = re.compile(r'expect\s+"([^"]*)"')
_FILE = re.compile(r"\bfile\s+(\S+)")


@dataclass
class Block:
    """One fenced code block of a page, with its test marker (if any)."""

    page: str
    line: int
    lang: str
    code: str
    tested: bool
    exempt: bool = False
    replace: list[tuple[str, str]] = field(default_factory=list)
    expect: list[str] = field(default_factory=list)
    file: str | None = None

    def runnable(self) -> str:
        code = self.code
        for old, new in self.replace:
            assert old in code, f"{self.page}:{self.line}: {old!r} is not in the block"
            code = code.replace(old, new)
        return code


def parse_blocks(path: Path, root: Path = DOCS) -> list[Block]:
    """Every fenced block of a Markdown page, with the marker on the line just above it."""
    lines = path.read_text(encoding="utf-8").splitlines()
    rel = str(path.relative_to(root))
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        fence = _FENCE.match(lines[i])
        if not fence:
            i += 1
            continue
        start = i
        above = lines[i - 1].strip() if i > 0 else ""
        marker = _MARKER.match(above)
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        args = marker["args"] if marker else ""
        file_match = _FILE.search(args)
        blocks.append(
            Block(
                page=rel,
                line=start + 1,
                lang=fence["lang"],
                code="\n".join(lines[start + 1 : j]) + "\n",
                tested=marker is not None,
                exempt=_EXEMPT.match(above) is not None,
                replace=_REPLACE.findall(args),
                expect=_EXPECT.findall(args),
                file=file_match[1] if file_match else None,
            )
        )
        i = j + 1
    return blocks


def pages_with_tests() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*.md") if any(b.tested for b in parse_blocks(p)))


def _env() -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg", "NO_COLOR": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def run_block(block: Block, cwd: Path) -> str:
    """Run one tested block in ``cwd``; return its output (stdout and stderr)."""
    code = block.runnable()
    if block.file:
        (cwd / block.file).write_text(code, encoding="utf-8")
        return ""
    if block.lang in ("sh", "bash", "console"):
        cmd = ["bash", "-e", "-o", "pipefail", "-c", code]
    elif block.lang == "python":
        cmd = [sys.executable, "-c", code]
    else:
        raise AssertionError(f"{block.page}:{block.line}: cannot run a {block.lang!r} block")
    done = subprocess.run(
        cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=900, check=False
    )
    out = done.stdout + done.stderr
    assert done.returncode == 0, (
        f"{block.page}:{block.line} exited {done.returncode}:\n{code}\n--- output\n{out[-3000:]}"
    )
    for text in block.expect:
        assert text in out, f"{block.page}:{block.line}: {text!r} not in the output:\n{out[-3000:]}"
    return out


def test_the_marker_parser_reads_replacements_expectations_and_files(tmp_path: Path) -> None:
    page = tmp_path / "p.md"
    page.write_text(
        '<!-- tested: "a=1,2" => "a=1"; expect "done" -->\n```sh\necho a=1,2 done\n```\n\n'
        "```sh\necho untested\n```\n<!-- tested: file x.py -->\n```python\nX = 1\n```\n"
    )
    blocks = parse_blocks(page, root=tmp_path)
    assert [b.tested for b in blocks] == [True, False, True]
    assert blocks[0].replace == [("a=1,2", "a=1")] and blocks[0].expect == ["done"]
    assert blocks[0].runnable() == "echo a=1 done\n"
    assert blocks[2].file == "x.py" and blocks[2].code == "X = 1\n"


def test_a_failing_block_fails_with_its_page_and_line(tmp_path: Path) -> None:
    block = Block(page="p.md", line=3, lang="sh", code="false\n", tested=True)
    with pytest.raises(AssertionError, match=r"p\.md:3 exited 1"):
        run_block(block, tmp_path)
    block = Block(page="p.md", line=3, lang="sh", code="echo hi\n", tested=True, expect=["bye"])
    with pytest.raises(AssertionError, match="'bye' not in the output"):
        run_block(block, tmp_path)


def test_every_tutorial_command_block_is_tested() -> None:
    untested = [
        f"{b.page}:{b.line}"
        for p in sorted((DOCS / "tutorial").glob("*.md"))
        for b in parse_blocks(p)
        if b.lang == "sh" and not b.tested and not b.exempt
    ]
    assert not untested, f"tutorial command blocks without a <!-- tested --> marker: {untested}"
    assert len(pages_with_tests()) >= 4


@pytest.mark.slow
@pytest.mark.parametrize("page", pages_with_tests(), ids=lambda p: str(p.relative_to(DOCS)))
def test_the_pages_tested_blocks_run_as_written(page: Path, tmp_path: Path) -> None:
    for name in ("datasets", "templates"):
        (tmp_path / name).symlink_to(REPO / name, target_is_directory=True)
    for block in parse_blocks(page):
        if block.tested:
            run_block(block, tmp_path)


def test_every_config_key_has_a_documented_meaning() -> None:
    from eval.docsgen import undocumented_keys

    assert undocumented_keys() == []


def test_the_config_reference_lists_every_group_option_and_key() -> None:
    import yaml

    from eval.docsgen import config_dir, configs_page, flatten, groups

    page = configs_page()
    for group, paths in groups().items():
        for path in paths:
            assert f"### `{group}={path.stem}`" in page
            values = yaml.safe_load(path.read_text()) or {}
            if "# @package _global_" in path.read_text():
                continue
            for key in flatten(values):
                if key.split(".")[0] not in ("name", "kind", "_target_", "defaults"):
                    assert f"`{group}.{key}`" in page, (group, path.stem, key)
    assert "`particles`" in page and "`output.resume`" in page
    assert (config_dir() / "config.yaml").is_file()


def test_config_comments_become_the_meaning_of_their_keys(tmp_path: Path) -> None:
    from eval.docsgen import parse_config

    f = tmp_path / "opt.yaml"
    f.write_text(
        "# The option.\n#   python -m eval opt=x\nname: x\n"
        "# above the key\nalpha: 1.0\nbeta: [1, 2]   # inline, with a # inside\n\n"
        "nested:\n  gamma: 'a # b'   # the gamma\n"
    )
    cfg = parse_config(f)
    assert cfg.doc == "The option.\n\n```sh\npython -m eval opt=x\n```"
    assert cfg.key_docs == {
        "alpha": "above the key",
        "beta": "inline, with a # inside",
        "nested.gamma": "the gamma",
    }
    assert cfg.values["nested"] == {"gamma": "a # b"}


def test_each_apps_help_shows_its_usage_keys_and_examples() -> None:
    from eval.docsgen import app_help

    run_help = app_help("eval")
    assert "Usage: python -m eval" in run_help and "Examples:" in run_help
    from eval.docsgen import groups

    for group, paths in groups().items():
        assert group in run_help
        for path in paths:
            if path.stem != "default":  # dataset=default is described as "default (bundled...)"
                assert path.stem in run_help, (group, path.stem)
    grade_help = app_help("eval.grade")
    assert "Usage: python -m eval.grade" in grade_help and "submissions=" in grade_help
    for not_for_grading in ("estimator:", "resampler", "extractor", "motion:", "dataset:"):
        assert not_for_grading not in grade_help
    for module in ("eval.report", "eval.bench"):
        text = app_help(module)
        assert f"usage: python -m {module}" in text and "examples:" in text


def test_the_readme_is_short_and_its_quick_start_is_what_ci_runs() -> None:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= 150
    quick = readme.split("## Quick start", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
    first, second = quick.strip().splitlines()
    assert first == "python -m pip install -e . && python -m eval estimator=pf particles=1000"
    assert second in (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    for target in re.findall(r"\]\(((?:docs/)[^)#]+)", readme):
        assert (REPO / target).is_file(), target


@pytest.mark.slow
def test_the_site_builds_with_no_broken_link_or_reference(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs", reason="the docs extra is not installed")
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=REPO,
        env={**_env(), "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    warnings = [line for line in done.stderr.splitlines() if "WARNING" in line]
    assert done.returncode == 0, "mkdocs build --strict failed:\n" + "\n".join(warnings[:20])
    assert (tmp_path / "reference" / "configs" / "index.html").is_file()
