"""MkDocs hook: the docstrings' Sphinx roles (``:class:`~ddmpc.sim.ClosedLoop```, ``:func:``, ...)
shown as code, as Sphinx shows them (``~`` keeps the last name only), instead of the raw role."""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|exc|obj|const):<code>(~?)([^<]*)</code>")


def _code(match: re.Match) -> str:
    tilde, target = match.groups()
    return f"<code>{target.rsplit('.', 1)[-1] if tilde else target}</code>"


def on_page_content(html: str, page, config, files) -> str:
    return _ROLE.sub(_code, html)
