"""The robot file's section models (pydantic) and the formatter of their problems.

A section is a frozen pydantic model: each key's type, default and bound written once, as
a field. ``check`` validates one TOML table against it and writes every problem as one line
in the robot file's style, ``[section.sub] key must be > 0, got 0``, so that one load
reports every bad key at once.
"""

from __future__ import annotations

import typing
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError
from pydantic.config import JsonDict
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails

KeyPath = tuple[str, ...]
S = TypeVar("S", bound="Section")


class Section(BaseModel):
    """One table of the robot file: frozen, strict types, no unknown keys."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


def _empty_is_none(value: object) -> object:
    return None if value == "" else value


def _as_tuple(value: object) -> object:
    return tuple(value) if isinstance(value, list) else value


# Field types in the robot file's words: a finite number (int or float, stored as float),
# a non-empty string, an optional string that "" switches off, a list of non-empty strings.
Number = Annotated[float, Field(allow_inf_nan=False)]
Text = Annotated[str, Field(min_length=1)]
OptionalText = Annotated[Text | None, BeforeValidator(_empty_is_none)]
Texts = Annotated[tuple[Text, ...], BeforeValidator(_as_tuple)]


def hint(text: str) -> JsonDict:
    """A field's ``json_schema_extra``: words shown after ``KEY is required``."""
    return {"hint": text}


def where(path: KeyPath) -> str:
    """``("can", "wheel")`` -> ``"[can.wheel]"``."""
    return "[" + ".".join(path) + "]"


class Problems(list[str]):
    """The messages of one load, in file order."""

    def add(self, path: KeyPath, text: str) -> None:
        self.append(f"{where(path)} {text}")


def table(problems: Problems, path: KeyPath, value: Any) -> dict[str, Any] | None:
    """``value`` if it is a table (absent: empty), else None with a problem noted."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        problems.add(path, f"must be a table, got {value!r}")
        return None
    return value


def resolve(base_dir: Path, value: str) -> Path:
    """A path from the robot file: ``~`` expanded, relative to the robot file's folder;
    ValueError where ``~user`` names no user this machine knows."""
    try:
        path = Path(value).expanduser()
    except RuntimeError as exc:  # pathlib: "Could not determine home directory."
        raise ValueError(f"{value!r}: {exc}") from None
    return path if path.is_absolute() else (base_dir / path).resolve()


def check(
    model: type[S],
    problems: Problems,
    path: KeyPath,
    given: dict[str, Any],
    *,
    extra: tuple[str, ...] = (),
    defaults: dict[str, Any] | None = None,
    context: dict[str, Any] | None = None,
) -> S | None:
    """``given`` (keys in ``extra`` left out, ``defaults`` under it) as a ``model``, or
    None with every problem noted in the file's order. ``context`` reaches validators
    (``base_dir``: the folder relative paths resolve against)."""
    data = {**(defaults or {}), **{k: v for k, v in given.items() if k not in extra}}
    try:
        return model.model_validate(data, context=context)
    except ValidationError as exc:
        order = {name: i for i, name in enumerate(given)}
        lines = [_line(model, path, e, extra) for e in exc.errors()]
        keys = [order.get(str(e["loc"][0]) if e["loc"] else "", len(order)) for e in exc.errors()]
        problems.extend(line for _, line in sorted(zip(keys, lines, strict=True), key=_first))
        return None


def _first(item: tuple[int, str]) -> int:
    return item[0]


def _line(model: type[Section], path: KeyPath, error: ErrorDetails, extra: tuple[str, ...]) -> str:
    """One pydantic error as ``[path] key must ...``; nested sections extend the path."""
    loc = [str(part) for part in error["loc"]]
    while len(loc) > 1 and _section_of(model.model_fields.get(loc[0])) is not None:
        nested = _section_of(model.model_fields[loc[0]])
        assert nested is not None
        path, model, loc = (*path, loc[0]), nested, loc[1:]
    if not loc:  # a check across keys (a model validator): its message is the whole line
        return f"{where(path)} {_custom(error)}"
    name = loc[0]
    info = model.model_fields.get(name)
    kind = error["type"]
    if kind == "extra_forbidden":
        return f"{where(path)} unknown key {name!r}; known: {sorted([*model.model_fields, *extra])}"
    assert info is not None
    if kind == "missing":
        extra_info = info.json_schema_extra
        words = extra_info.get("hint", "") if isinstance(extra_info, dict) else ""
        return f"{where(path)} {name} is required{words}"
    if kind == "model_type" and _section_of(info) is not None:
        return f"{where((*path, name))} must be a table, got {error['input']!r}"
    return f"{where(path)} {name} {_must(info, error)}"


def _must(info: FieldInfo, error: ErrorDetails) -> str:
    """The ``must ...`` text of one key's error (today's words for each kind of problem)."""
    kind, ctx, value = error["type"], error.get("ctx", {}), error["input"]
    got = f", got {value!r}"
    if kind in ("value_error", "assertion_error"):
        return _custom(error)
    if "tuple" in _annotation_text(info):
        return f"must be a list of non-empty strings{got}"
    low, high = _bound(info, "ge"), _bound(info, "le")
    simple = {
        "float_type": "must be a number",
        "int_type": "must be an integer",
        "finite_number": "must be finite",
        "string_type": "must be a non-empty string",
        "string_too_short": "must be a non-empty string",
        "bool_type": "must be true or false",
    }
    if kind in simple:
        return simple[kind] + got
    if kind == "greater_than":
        return f"must be > {ctx['gt']:g}{got}"
    if kind in ("greater_than_equal", "less_than_equal") and low is not None and high is not None:
        return f"must be in {low:g}..{high:g}{got}"
    if kind == "greater_than_equal":
        return f"must be >= {ctx['ge']:g}{got}"
    if kind == "less_than_equal":
        return f"must be <= {ctx['le']:g}{got}"
    if kind == "literal_error":
        return f"must be one of {list(_choices(info.annotation))}{got}"
    return f"{error['msg'].lower()}{got}"  # pragma: no cover - a kind no field here uses


def _custom(error: ErrorDetails) -> str:
    """The text a validator raised (ValueError("must not be zero")), as written."""
    cause = error.get("ctx", {}).get("error")
    return str(cause) if cause is not None else error["msg"]


def _bound(info: FieldInfo, name: str) -> float | None:
    for item in info.metadata:
        value = getattr(item, name, None)
        if value is not None:
            return float(value)
    return None


def _annotation_text(info: FieldInfo) -> str:
    return str(info.annotation)


def _choices(annotation: Any) -> tuple[Any, ...]:
    """The values of a ``Literal`` (also inside ``X | None``)."""
    if typing.get_origin(annotation) is Literal:
        return typing.get_args(annotation)
    for arg in typing.get_args(annotation):
        found = _choices(arg)
        if found:
            return found
    return ()


def _section_of(info: FieldInfo | None) -> type[Section] | None:
    """The nested Section type of a field (a sub-table), else None."""
    annotation = info.annotation if info is not None else None
    if isinstance(annotation, type) and issubclass(annotation, Section):
        return annotation
    return None
