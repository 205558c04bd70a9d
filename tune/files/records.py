"""The one strict JSON reader of the files ``tune`` reads back (sweep cell records, a checkpoint's
meta): every number a finite float, nesting within Python's limit, each failure one InputError line.

Python's :func:`json.loads` takes ``NaN``, ``Infinity`` and ``-Infinity`` and turns a literal beyond
a float's range (``1e309``) into an infinity, so a file altered by hand, or written by another tool,
could carry values that no search produces into tables, CSV files and further searches. Here such a
literal is refused, naming where it sits (``best_gains.k1``, ``history[3].best_cost``); a document
nested deeper than the interpreter can parse is refused too, not left to raise RecursionError.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from ..errors import InputError

MAX_INTEGER_DIGITS = 400  # beyond this an integer is far outside a float's range (1.8e308)
MAX_SHOWN = 40  # characters of a literal or a field name shown in a message


class NotJSON(InputError):
    """The text is not JSON at all (not UTF-8, or a syntax error), as opposed to JSON whose values
    are refused: a caller may treat such a file as no record (a sweep then reruns the cell)."""


class _Refused(str):
    """A number literal that is not a finite float, kept as its text until the walk names it."""


def _constant(text: str) -> _Refused:
    return _Refused(text)  # NaN, Infinity, -Infinity


def _float(text: str) -> float | _Refused:
    value = float(text)
    return value if math.isfinite(value) else _Refused(text)


def _int(text: str) -> int | _Refused:
    # The length test comes first: int() of more than 4,300 digits raises ValueError by itself.
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        return _Refused(text)
    value = int(text)
    try:
        float(value)
    except OverflowError:
        return _Refused(text)
    return value


def _shorten(text: str) -> str:
    return text if len(text) <= MAX_SHOWN else text[: MAX_SHOWN - 3] + "..."


def _literal(bad: _Refused) -> str:
    """How a message shows a refused literal, with why it is refused."""
    digits = bad.lstrip("-")
    if digits.isdigit() and len(bad) > MAX_SHOWN:
        return f"an integer of {len(digits)} digits, beyond a float's range"
    if bad in ("NaN", "Infinity", "-Infinity"):
        return f"{bad}, not a finite number"
    return f"{_shorten(bad)}, beyond a float's range"


def _child(path: str, key: object) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    name = _shorten(str(key))
    return f"{path}.{name}" if path else name


def _first_refused(doc: Any) -> tuple[str, _Refused] | None:
    """(where, literal) of the first refused literal in ``doc``, None if there is none. The walk
    keeps its own stack, so a document as deep as json.loads allows cannot overflow Python's."""
    stack: list[tuple[str, Any]] = [("", doc)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, _Refused):
            return path or "the document", value
        if isinstance(value, dict):
            items = list(value.items())
        elif isinstance(value, list):
            items = list(enumerate(value))
        else:
            continue
        stack.extend((_child(path, k), v) for k, v in reversed(items))
    return None


def parse_json(text: str, what: str) -> Any:
    """The JSON document in ``text``; ``what`` names it in messages (``"sweep record 'x.json'"``).

    Raises:
        NotJSON: a syntax error.
        InputError: NaN, Infinity, -Infinity or a number beyond a float's range anywhere (the
            message names the field), or nesting too deep to parse.
    """
    try:
        doc = json.loads(text, parse_constant=_constant, parse_float=_float, parse_int=_int)
    except json.JSONDecodeError as exc:
        raise NotJSON(f"{what} is not valid JSON ({exc})") from None
    except RecursionError:
        raise InputError(f"{what} is nested too deeply to be read") from None
    bad = _first_refused(doc)
    if bad is not None:
        where, literal = bad
        raise InputError(f"{what}: {where} is {_literal(literal)}")
    return doc


def read_json(path: str | os.PathLike, what: str, max_bytes: int) -> Any:
    """The JSON document in the file at ``path`` (at most ``max_bytes``), read with
    :func:`parse_json`; ``what`` names the kind of file (``"sweep record"``).

    Raises:
        NotJSON: the file is not UTF-8 text, or not JSON.
        InputError: it cannot be read, is larger than ``max_bytes``, or holds a refused value.
    """
    name = f"{what} {os.fspath(path)!r}"
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"cannot read {name}: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise InputError(f"{name} is larger than {max_bytes} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise NotJSON(f"{name} is not UTF-8 text (byte offset {exc.start})") from None
    return parse_json(text, name)
