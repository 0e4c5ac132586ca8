"""Reading what a user hands ddmpc: files and the documents parsed from them, bounded.

Every loader (scenarios, maps, BARN and DynaBARN worlds, CSV references) reads through
:func:`read_input`, which takes regular files only (a FIFO would block for ever, ``/dev/zero``
reports a size of 0 and never ends) and at most a stated number of bytes. A parsed YAML
document is checked with :func:`check_document` (no deeper than :data:`MAX_DEPTH`); a JSON
file is parsed with :func:`load_json`, its integers checked as they are read (walking a
150-world file afterwards cost 54 ms a load). Either way no integer beyond what a float holds
gets through (YAML and JSON parse ``10**400`` exactly; every check that calls ``float()`` or
``math.isfinite`` on it then raises ``OverflowError``). Errors are ``error(message)``, the
message naming ``what`` and the place in the document.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

__all__ = ["read_input", "check_document", "load_json", "MAX_DEPTH"]

#: how deep a parsed document may nest (a scenario is 3 levels deep, a DynaBARN world 5)
MAX_DEPTH = 32
#: the largest integer a document may hold: beyond a float's range every number check fails
MAX_INT = int(sys.float_info.max)
MAX_INT_DIGITS = len(str(MAX_INT))


def read_input(path, what: str, max_bytes: int, error: type[Exception] = ValueError, text: bool = True):
    """The contents of the regular file ``path``: a str (UTF-8) or, with ``text=False``, bytes.
    Raises ``error`` naming ``what`` when it is not a regular file (a directory, a FIFO, a
    device), cannot be read, holds more than ``max_bytes`` bytes or is not UTF-8 text."""
    p = Path(path)
    try:
        if not p.exists():
            raise error(f"{what}: cannot read {str(p)!r} (no such file)")
        if not p.is_file():
            raise error(f"{what}: {str(p)!r} is not a regular file")
        with open(p, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{what}: cannot read {str(p)!r} ({exc.strerror or type(exc).__name__})") from None
    if len(data) > max_bytes:
        raise error(f"{what}: {str(p)!r} is larger than {max_bytes} bytes")
    if not text:
        return data
    try:
        return data.decode("utf-8-sig")        # a byte-order mark some editors write is not text
    except UnicodeDecodeError:
        raise error(f"{what}: {str(p)!r} is not UTF-8 text") from None


def check_document(doc, what: str, error: type[Exception] = ValueError, max_depth: int = MAX_DEPTH,
                   prefix: bool = True):
    """``doc`` (parsed YAML or JSON) if it nests at most ``max_depth`` deep and holds no integer
    beyond a float's range; else raises ``error`` naming the place (``what.key[3].field``, or
    without ``prefix`` ``key[3].field``, as a scenario's fields are named). Iterative: a
    document too deep for Python's recursion is refused, not crashed on."""
    stack = [(doc, what, 0)]
    seen: set[int] = set()       # YAML's aliases share a node: each is walked once (an alias bomb is not)
    while stack:
        node, where, depth = stack.pop()
        if isinstance(node, bool):
            continue
        if isinstance(node, int):
            if abs(node) > MAX_INT:
                raise error(f"{where}: {str(node)[:20]}... is too large a number")
            continue
        if isinstance(node, (dict, list)):
            if depth >= max_depth:
                raise error(f"{where}: nested more than {max_depth} levels deep")
            if id(node) in seen:
                continue
            seen.add(id(node))
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for key, value in items:
                if isinstance(node, dict) and not isinstance(key, (str, int, float, bool)) and key is not None:
                    raise error(f"{where}: a key of type {type(key).__name__}")
                if isinstance(node, dict):
                    child = str(key) if depth == 0 and not prefix else f"{where}.{key}"
                else:
                    child = f"{where}[{key}]"
                stack.append((value, child, depth + 1))
    return doc


def load_json(path, what: str, max_bytes: int, error: type[Exception] = ValueError, kind: str = "JSON"):
    """The parsed JSON file ``path``, read by :func:`read_input`, no integer in it beyond a
    float's range (checked as it is parsed); else ``error`` naming ``what`` (``kind``: what the
    file should be, for the message)."""
    text = read_input(path, what, max_bytes, error)

    def bounded_int(digits: str) -> int:
        value = int(digits) if len(digits) <= MAX_INT_DIGITS + 1 else None      # no 4000-digit conversions
        if value is None or abs(value) > MAX_INT:
            raise _HugeInteger(len(digits))
        return value

    try:
        return json.loads(text, parse_int=bounded_int)
    except _HugeInteger as exc:
        raise error(f"{what}: {str(path)!r} holds an integer of {exc.args[0]} digits, too large a number") from None
    except (json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise error(f"{what}: {str(path)!r} is not a {kind} file ({type(exc).__name__})") from None


class _HugeInteger(Exception):
    """Raised out of the JSON parser: an integer literal of ``args[0]`` digits beyond a float."""
