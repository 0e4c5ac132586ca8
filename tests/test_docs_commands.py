"""The command lines the README, the tutorials and the how-to guides show are real: every
``ddmpc ...`` line parses with the CLI's own parser, and every option a synopsis names exists on
its subcommand (a renamed or removed option fails here, not in a reader's shell)."""

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from ddmpc.adapters.cli import _build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs" / "tutorials").glob("*.md")),
        *sorted((ROOT / "docs" / "how-to").glob("*.md"))]
#: a synopsis, not a command: optional parts in brackets, or placeholders in capitals
_SYNOPSIS = re.compile(r"\[|\.\.\.|\b[A-Z][A-Z0-9_]{2,}\b")


def _command_lines(path: Path) -> list[str]:
    """The ``ddmpc`` lines of the shell blocks (``` fences other than python), continuations
    (a trailing backslash, or an indented line after a synopsis) joined and comments dropped."""
    lines = []
    for block in re.findall(r"```(\w*)\n(.*?)```", path.read_text(), flags=re.S):
        lang, text = block
        if lang == "python":
            continue
        text = re.sub(r"\\\n\s*", " ", text)
        previous = None
        for raw in text.splitlines():
            line = raw.split(" #", 1)[0].strip()
            if line.startswith("ddmpc "):
                lines.append(line)
                previous = len(lines) - 1
            elif raw.startswith((" ", "\t")) and line and previous is not None:
                lines[previous] += " " + line        # a synopsis carried on indented lines
            else:
                previous = None
    return lines


CASES = [(path.relative_to(ROOT).as_posix(), line) for path in DOCS for line in _command_lines(path)]


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_docs_show_commands():
    shown = {doc for doc, _ in CASES}
    assert len(CASES) >= 20 and shown >= {"docs/tutorials/first-tracking-loop.md", "docs/tutorials/navigation.md"}


@pytest.mark.parametrize("doc, line", CASES, ids=[f"{d}:{i}" for i, (d, _) in enumerate(CASES)])
def test_a_documented_command_parses(doc, line):
    parser = _build_parser()
    argv = shlex.split(line)[1:]
    if _SYNOPSIS.search(line):
        sub = _subcommands(parser)[argv[0]]
        known = {s for a in sub._actions for s in a.option_strings}
        named = {t.strip("[]|,.").split("=")[0] for t in re.findall(r"--[\w-]+", line)}
        assert named <= known, f"{doc}: {sorted(named - known)} not options of ddmpc {argv[0]}"
        return
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            parser.parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{doc}: `{line}` does not parse (exit {exc.code}): {err.getvalue().strip()}")
