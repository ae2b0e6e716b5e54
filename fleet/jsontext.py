"""JSON as the agent publishes it, read strictly: UTF-8 text, no NaN or Infinity (the agent
writes neither: agent/api.py), nested no deeper than the parser can follow. Anything else
from the network is a ``NotJson`` naming why, never another error type."""

from __future__ import annotations

import json
import re
from typing import Any

from contract.jsonsafe import utf8_text


class NotJson(ValueError):
    """Bytes that are not strict JSON; the message says why."""


def _refuse(constant: str) -> Any:
    raise NotJson(f"not JSON: {constant} (the agent publishes null)")


def _null(constant: str) -> Any:
    return None


def loads(raw: bytes | bytearray | memoryview | str,
          nan_as_null: bool = False) -> tuple[Any, str]:
    """The value of ``raw`` and its text (UTF-8, without a BOM), or NotJson; NaN and
    Infinity refused, or read as null with ``nan_as_null`` (a reply shown, not stored)."""
    if isinstance(raw, str):
        text = raw
    else:
        try:
            text = bytes(raw).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise NotJson(f"not JSON: not UTF-8 ({exc})") from None
    try:
        value = json.loads(text, parse_constant=_null if nan_as_null else _refuse)
    except NotJson:
        raise
    except RecursionError:
        raise NotJson("not JSON: nested too deeply") from None
    except ValueError as exc:
        raise NotJson(f"not JSON: {exc}") from None
    if _SURROGATE_ESCAPE.search(text) and not _encodable(value):
        raise NotJson("not JSON text a database or a page can hold: a lone surrogate escape")
    return value, text


# Where a decoded string can hold a lone surrogate: a \uD800-\uDFFF escape (a pair is one
# character once decoded; the full check runs only where the text has such an escape).
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F]")


def _encodable(value: Any) -> bool:
    try:
        return utf8_text(json.dumps(value, ensure_ascii=False))
    except RecursionError:
        return False


def storable(value: Any) -> str | None:
    """``value`` if it is a string a database column can hold (no lone surrogate from a
    ``\\ud800`` escape), else None."""
    return value if isinstance(value, str) and utf8_text(value) else None
