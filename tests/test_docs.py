"""The docs run: every Python block in README.md and docs/**/*.md executes on its own, and
every ``agc-vln`` command they show parses.

Conventions for whoever writes a doc page:

- A fenced block whose info string is ``python`` (or ``py``) is a program: it runs in a
  fresh namespace (no names from earlier blocks), in an empty temporary directory, with
  the environment restored afterwards. Print what the reader should look at.
- An HTML comment on the line before the fence changes that (it is invisible on GitHub
  and in the mkdocs site): ``<!-- docs-test: slow -->`` runs the block only with
  ``pytest -m slow`` (whole episodes, training); ``<!-- docs-test: skip REASON -->`` only
  compiles it (a network model, an API key, a file the reader makes first). Say the
  reason in the block too, as a comment, so a reader knows what it needs.
- In every other fenced block (bash, console, unlabelled), each ``agc-vln ...`` command
  is parsed by the real command line (nothing runs). A command with ``[`` is a usage
  synopsis: each ``--option`` it names must exist. A bare upper-case word (``N``, ``DIR``,
  ``PATH``) is a placeholder and stands for a value.
- Inline code that starts with ``agc-vln`` names a subcommand and options: both must exist.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import shlex
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
PYTHON = {"python", "py", "python3"}
MARKER_RE = re.compile(r"^\s*<!--\s*docs-test:\s*(\S+)\s*(.*?)\s*-->\s*$")
FENCE_RE = re.compile(r"^(\s*)(`{3,}|~{3,})\s*([^`\s]*)")
PLACEHOLDER_RE = re.compile(r"^[A-Z][A-Z_]*$")
BLOCK_TIMEOUT_S = 600  # a block that hangs fails instead of holding the test run


@dataclass(frozen=True)
class Block:
    """One fenced block: its page, the line of its first code line, language and text."""

    page: str
    line: int
    lang: str
    code: str
    marker: str | None = None  # "slow" or "skip"
    reason: str = ""

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def fenced_blocks(path: Path) -> tuple[list[Block], str]:
    """The page's fenced blocks, and its text with them blanked out (for inline code)."""
    page = str(path.relative_to(ROOT))
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks, prose, i = [], [], 0
    while i < len(lines):
        m = FENCE_RE.match(lines[i])
        if not m:
            prose.append(lines[i])
            i += 1
            continue
        indent, fence, lang = m.groups()
        end = i + 1
        while end < len(lines) and not lines[end].strip().startswith(fence):
            end += 1
        if end == len(lines):
            raise AssertionError(f"{page}:{i + 1}: the fence {fence} is never closed")
        marker, reason = None, ""
        before = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        mm = MARKER_RE.match(before)
        if mm:
            marker, reason = mm.groups()
            if marker not in ("slow", "skip"):
                raise AssertionError(f"{page}:{i}: unknown docs-test marker {marker!r}")
        body = [x[len(indent) :] if x.startswith(indent) else x for x in lines[i + 1 : end]]
        blocks.append(Block(page, i + 2, lang.lower(), "\n".join(body), marker, reason))
        prose.extend([""] * (end - i + 1))
        i = end + 1
    return blocks, "\n".join(prose)


BLOCKS: list[Block] = []
INLINE: list[tuple[str, str]] = []  # (page:line, inline code starting with agc-vln)
for _path in PAGES:
    _blocks, _prose = fenced_blocks(_path)
    BLOCKS += _blocks
    for _m in re.finditer(r"(?<!`)`([^`]+)`(?!`)", _prose):
        _span = " ".join(_m.group(1).split())
        if _span == "agc-vln" or _span.startswith("agc-vln "):
            _line = _prose.count("\n", 0, _m.start()) + 1
            INLINE.append((f"{_path.relative_to(ROOT)}:{_line}", _span))
PYTHON_BLOCKS = [b for b in BLOCKS if b.lang in PYTHON]
SHELL_BLOCKS = [b for b in BLOCKS if b.lang not in PYTHON]


def _python_params():
    for b in PYTHON_BLOCKS:
        marks = [pytest.mark.slow] if b.marker == "slow" else []
        yield pytest.param(b, id=b.id, marks=marks)


def compiled(block: Block):
    # Leading newlines make tracebacks name the page's own line numbers.
    return compile("\n" * (block.line - 1) + block.code, block.page, "exec")


@contextlib.contextmanager
def time_limit(seconds: float):
    def expire(signum, frame):
        raise TimeoutError(f"the block ran for more than {seconds:.0f} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_the_docs_have_blocks():
    pages = {b.page for b in PYTHON_BLOCKS}
    assert {"README.md", "docs/vlm.md", "docs/env.md"} <= pages, pages
    assert any("agc-vln bench" in b.code for b in SHELL_BLOCKS)


@pytest.mark.parametrize("block", [pytest.param(b, id=b.id) for b in PYTHON_BLOCKS])
def test_python_block_compiles(block):
    compiled(block)


@pytest.mark.parametrize("block", list(_python_params()))
def test_python_block_runs(block, tmp_path, monkeypatch):
    if block.marker == "skip":
        pytest.skip(f"marked skip: {block.reason or 'no reason given'}")
    code = compiled(block)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [block.page])  # not pytest's arguments
    environ = dict(os.environ)
    try:
        with time_limit(BLOCK_TIMEOUT_S):
            exec(code, {"__name__": "__main__"})
    finally:
        os.environ.clear()
        os.environ.update(environ)


# -- agc-vln commands ------------------------------------------------------------------------


def shell_commands(block: Block) -> list[list[str]]:
    """The ``agc-vln`` commands of a shell block, as argument lists (comments dropped,
    continuation lines joined, ``a && b`` split)."""
    logical: list[str] = []
    for raw in block.code.splitlines():
        line = raw.rstrip()
        if line.lstrip().startswith("$ "):
            line = line.lstrip()[2:]
        continues = logical and (logical[-1].endswith("\\") or line.lstrip().startswith("["))
        if continues:
            logical[-1] = logical[-1].rstrip("\\") + " " + line.strip()
        else:
            logical.append(line)
    commands = []
    for line in logical:
        if "agc-vln" not in line:  # prose, trees, other programs' commands
            continue
        synopsis = "[" in line
        lexer = shlex.shlex(line, posix=True, punctuation_chars=not synopsis)
        lexer.whitespace_split = True
        lexer.commenters = "#"
        words: list[str] = []
        for token in [*lexer, ";"]:
            if token in ("&&", "||", ";", "|", ";;", "&"):
                if words and words[0] == "agc-vln":
                    commands.append(words)
                words = []
            else:
                words.append(token)
    return commands


class _Parsed(BaseException):
    """Raised in place of running a command, once its arguments have parsed."""


def dry_parse(argv: list[str]) -> tuple[int, str]:
    """Parse ``agc-vln ARGV`` through the real entry point, stopping right after argparse
    accepted it: (0, "") or (exit code, argparse's message)."""
    from agc_agents.cli import main

    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, *args, **kwargs):
        original(self, *args, **kwargs)
        raise _Parsed

    err = io.StringIO()
    with (
        pytest.MonkeyPatch.context() as mp,
        contextlib.redirect_stderr(err),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        mp.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
        try:
            main(argv)
        except _Parsed:
            return 0, ""
        except SystemExit as e:
            return int(e.code or 0), err.getvalue()
    return -1, "the command ran without parsing its arguments"


def known_options(*subcommand: str) -> set[str]:
    """The ``--options`` that ``agc-vln [SUBCOMMAND] --help`` lists."""
    from agc_agents.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        main([*subcommand, "--help"])
    return set(re.findall(r"--[a-z][\w-]*", out.getvalue()))


def unknown_names(argv: list[str]) -> str | None:
    """What ``argv`` names that the command line lacks (a subcommand, ``--options``)."""
    from agc_agents.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    words, scope = argv[1:], []  # no subcommand: the program's own options
    if words and not words[0].startswith("-"):
        first = words.pop(0)
        if not PLACEHOLDER_RE.match(first):  # `agc-vln SUBCOMMAND --help` names none
            if first not in sub.choices:
                return f"no subcommand {first!r} (there are {sorted(sub.choices)})"
            scope = [first]
    named = {m for w in words for m in re.findall(r"(?<![\w-])--[a-z][\w-]*", w)}
    unknown = named - known_options(*scope)
    where = " ".join(["agc-vln", *scope])
    return f"`{where}` has no option {sorted(unknown)}" if unknown else None


COMMANDS = [(b.id, argv) for b in SHELL_BLOCKS if b.marker != "skip" for argv in shell_commands(b)]


def test_the_docs_have_commands():
    assert len(COMMANDS) >= 5 and INLINE


@pytest.mark.parametrize(("where", "argv"), COMMANDS, ids=[w for w, _ in COMMANDS])
def test_command_parses(where, argv):
    if any("[" in w for w in argv):  # a usage synopsis
        assert unknown_names(argv) is None, f"{where}: {unknown_names(argv)}"
        return
    args = ["1" if PLACEHOLDER_RE.match(w) else w for w in argv[1:]]
    code, message = dry_parse(args)
    assert code == 0, f"{where}: `{shlex.join(argv)}` does not parse:\n{message}"


def test_inline_commands_name_real_options():
    problems = [(where, span, unknown_names(shlex.split(span))) for where, span in INLINE]
    assert not [p for p in problems if p[2]], [p for p in problems if p[2]]


# -- the API reference -----------------------------------------------------------------------

API_PAGES = sorted((ROOT / "docs" / "api").glob("*.md"))


def test_api_pages_name_importable_modules():
    import importlib

    targets = [
        (page.name, m.group(1))
        for page in API_PAGES
        for m in re.finditer(r"^::: ([\w.]+)", page.read_text(encoding="utf-8"), re.MULTILINE)
    ]
    assert len(targets) > 20
    missing = []  # a renamed module fails here, not only in the slow build
    for page, target in targets:
        try:
            importlib.import_module(target)
        except ImportError as e:
            missing.append(f"docs/api/{page}: ::: {target}: {e}")
    assert not missing, missing


def test_every_page_is_in_the_nav():
    """A page missing from mkdocs.yml's nav fails the strict build; say so in seconds."""
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    nav = re.search(r"^nav:\n((?:[ \t].*\n|\n)*)", config, re.MULTILINE)
    assert nav, "mkdocs.yml has no nav"
    listed = set(re.findall(r"[\w./-]+\.md", nav.group(1)))
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")}
    assert pages - listed == set(), f"add these pages to the nav in mkdocs.yml: {pages - listed}"
    assert listed - pages == set(), f"the nav names pages that do not exist: {listed - pages}"


@pytest.mark.slow
def test_api_reference_builds_strict(tmp_path):
    """``mkdocs build --strict``: a docstring naming something that does not exist, a
    broken link or a page missing from the nav fails (about 40 s)."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-5000:]
    assert (tmp_path / "api" / "env" / "index.html").is_file()
