"""Config errors: a pydantic error as ``(key path, what was expected)``, and the bounds of a file's data."""

from __future__ import annotations

import difflib
import math
import reprlib
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel

from ..exceptions import ConfigError
from ..schema import CONSTRUCTOR_RULE


def _unwrap(annotation: Any) -> Any:
    """Strip Annotated and Optional from a type."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin is Union or origin is types.UnionType:
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) == 1:
                annotation = args[0]
            else:
                return annotation
        else:
            return annotation


def _walk(model: Any, loc: tuple[Any, ...]) -> tuple[Any, list[str]]:
    """Follow ``loc`` through the schema; return the model reached and the path shown.

    Tags of discriminated unions (which pydantic puts in ``loc``) are dropped
    from the path shown.
    """
    shown: list[str] = []
    current: Any = model
    for part in loc:
        current = _unwrap(current)
        if isinstance(part, int):
            shown.append(f"[{part}]")
            if typing.get_origin(current) is list:
                current = typing.get_args(current)[0]
            continue
        if typing.get_origin(current) is Union:
            members = [_unwrap(m) for m in typing.get_args(current)]
            members = [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]
            tagged = [m for m in members if part in _tags(m)]
            if tagged:
                current = tagged[0]
                continue
        shown.append(f".{part}" if shown else str(part))
        if isinstance(current, type) and issubclass(current, BaseModel) and part in current.model_fields:
            current = current.model_fields[part].annotation
        else:
            current = None
    return _unwrap(current), shown


def _tags(model: type[BaseModel]) -> tuple[str, ...]:
    own = getattr(model, "tag", None)
    if isinstance(own, str):
        return (own,)
    for field_name in ("type", "mode", "kind"):
        field = model.model_fields.get(field_name)
        if field is not None and typing.get_origin(field.annotation) is Literal:
            return typing.get_args(field.annotation)
    return ()


def format_error(error: Any, model: type[BaseModel]) -> tuple[str, str]:
    """(key path, what was expected) for one pydantic error of ``model``."""
    loc = tuple(error["loc"])
    kind = error["type"]
    received = error.get("input")
    if kind == "extra_forbidden":
        parent, shown = _walk(model, loc[:-1])
        key = str(loc[-1])
        path = "".join(shown + [f".{key}" if shown else key])
        valid = sorted(parent.model_fields) if isinstance(parent, type) and issubclass(parent, BaseModel) else []
        close = difflib.get_close_matches(key, valid, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return path, f"unknown key {key!r}{hint}; expected one of {valid}"
    _, shown = _walk(model, loc)
    path = "".join(shown)
    if kind == "missing":
        return path, "required key is missing"
    if kind == CONSTRUCTOR_RULE:  # the constructor's own message, which says what it got; its block is the key
        message = str(error["msg"])
        last = str(loc[-1]) if loc else ""
        return path, message.removeprefix(f"{last}: ")
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        ctx = error.get("ctx", {})
        tag = str(ctx.get("discriminator", "")).strip("'")
        expected = ctx.get("expected_tags") or "a known kind"
        if kind == "union_tag_not_found":
            return f"{path}.{tag}", f"required key is missing; expected one of {expected}"
        return f"{path}.{tag}", f"unknown {tag} {ctx.get('tag')!r}; expected one of {expected}"
    message = error["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, ") :]
    if not loc:  # a rule over the whole document (unique names): its message names the key, the input is all of it
        return path, f"{message[0].lower()}{message[1:]}"
    return path, f"{message[0].lower()}{message[1:]}; got {short(received)}"


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 6, 40, 40


def short(value: Any) -> str:
    """A bounded ``repr``: a few items of a few levels (never the whole of a large or aliased value)."""
    text = _REPR.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


#: Bounds of a config file, checked before anything else reads it.
MAX_FILE_BYTES = 10_000_000
#: ... of the values it holds once its aliases are expanded, and of its nesting depth.
MAX_VALUES = 1_000_000
MAX_DEPTH = 64
#: Every number of a config, in the file's units, is within this bound (larger ones overflow once scaled or squared).
MAX_ABS = 1e12


def check_bounds(data: Any, path: str | Path) -> None:
    """Check the expanded size and depth of the YAML data, and every number's magnitude.

    Aliases count as many times as they are used; a number out of bounds is a
    ConfigError naming its key.
    """
    sizes: dict[int, int] = {}

    def size(node: Any, depth: int) -> int:
        if depth > MAX_DEPTH:
            raise ConfigError(str(path), "", f"nested deeper than {MAX_DEPTH} levels")
        if not isinstance(node, (dict, list)):
            return 1
        if id(node) in sizes:  # an alias: its expanded size once more, counted without walking it again
            return sizes[id(node)]
        items = node.values() if isinstance(node, dict) else node
        total = 1
        for item in items:
            total += size(item, depth + 1)
            if total > MAX_VALUES:
                raise ConfigError(str(path), "", f"the file expands to more than {MAX_VALUES:,} values (YAML anchors "
                                  "and aliases count each time they are used)")  # fmt: skip
        sizes[id(node)] = total
        return total

    size(data, 0)

    def numbers(node: Any, key: str, seen: set[int]) -> None:
        if isinstance(node, bool):
            return
        if isinstance(node, (int, float)):
            if math.isfinite(node) and abs(node) > MAX_ABS:  # inf and NaN: the models' "finite number" says it
                raise ConfigError(str(path), key, f"{short(node)} is beyond the bound of {MAX_ABS:g} on every number "
                                  "(in the file's units)")  # fmt: skip
            return
        if isinstance(node, (dict, list)):
            if id(node) in seen:
                return
            seen.add(id(node))
            pairs = node.items() if isinstance(node, dict) else enumerate(node)
            for k, item in pairs:
                numbers(item, f"{key}[{k}]" if isinstance(node, list) else (f"{key}.{k}" if key else str(k)), seen)

    numbers(data, "", set())
