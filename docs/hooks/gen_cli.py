"""MkDocs hook: the CLI reference is generated from ddmpc's argparse parser, so it cannot drift.

A page that contains the line ``<!-- ddmpc-cli-help -->`` gets, in its place, ``ddmpc --help``
and ``ddmpc SUBCOMMAND --help`` for every subcommand, as ``format_help()`` writes them."""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- ddmpc-cli-help -->"


def cli_help_markdown() -> str:
    """``ddmpc --help`` and each subcommand's help, as Markdown sections with code blocks."""
    os.environ["COLUMNS"] = "100"     # argparse wraps to the terminal: fix the width for a stable page
    from ddmpc.adapters.cli import _build_parser

    parser = _build_parser()
    parts = ["### `ddmpc`", "", "```text", parser.format_help().rstrip(), "```", ""]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                parts += [f"### `ddmpc {name}`", "", "```text", sub.format_help().rstrip(), "```", ""]
                for sub_action in sub._actions:     # `ddmpc bench tracking`, ...: one level deeper
                    if isinstance(sub_action, argparse._SubParsersAction):
                        for sub_name, leaf in sub_action.choices.items():
                            parts += [f"#### `ddmpc {name} {sub_name}`", "", "```text",
                                      leaf.format_help().rstrip(), "```", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER in markdown:
        markdown = markdown.replace(MARKER, cli_help_markdown())
    return markdown
