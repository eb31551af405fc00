r"""Value types and the strict base model shared by every config schema.

Every config model derives from :class:`StrictModel` (no unknown keys, strict
types, finite numbers, frozen). Joint values and angles may be written as
expressions of ``pi`` (``"9*pi/10"``), evaluated by :func:`parse_angle`.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError

from .exceptions import ModelError

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _eval_angle(node: ast.AST) -> float:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _eval_angle(node.operand)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return _OPS[type(node.op)](_eval_angle(node.left), _eval_angle(node.right))
    raise ValueError("not an arithmetic expression of numbers and pi")


#: The longest angle expression accepted [characters].
MAX_EXPRESSION = 200


def parse_angle(value: Any) -> Any:
    """A number, or a string such as ``"9*pi/10"`` evaluated to a float [rad]."""
    if isinstance(value, str):
        if len(value) > MAX_EXPRESSION:
            raise ValueError(f"expected a number or a short expression of pi such as '9*pi/10'; got a string of "
                             f"{len(value)} characters (at most {MAX_EXPRESSION})")  # fmt: skip
        try:
            result = _eval_angle(ast.parse(value.strip(), mode="eval").body)
        except (SyntaxError, ValueError, ZeroDivisionError, RecursionError, MemoryError) as err:
            raise ValueError(f"expected a number or an expression of pi such as '9*pi/10'; got {value!r}") from err
        return result
    return value


#: The file's unit of length -> [m]: ``units: mm`` scales every length by 1e-3.
LENGTH_SCALE = {"m": 1.0, "mm": 1e-3}

Angle = Annotated[float, BeforeValidator(parse_angle)]
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec6 = Annotated[list[float], Field(min_length=6, max_length=6)]
AngleVec3 = Annotated[list[Angle], Field(min_length=3, max_length=3)]
Name = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.]+$")]


class StrictModel(BaseModel):
    """Base of every config model: unknown keys, loose types, NaN and infinities are errors."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)
PositiveInt = Annotated[int, Field(gt=0)]


#: The pydantic error type of a constructor's rule (:func:`constructor_rules`).
CONSTRUCTOR_RULE = "constructor_rule"


def constructor_rules(build: Callable[[], Any]) -> None:
    """Run a constructor for its own rules: one source of each rule, reported by pydantic at the block's key.

    Its :class:`~geoavoid.exceptions.ModelError` becomes a pydantic error of
    type :data:`CONSTRUCTOR_RULE` with the same message (a config error then
    names the block, and the message what was expected and what it got).
    """
    try:
        build()
    except ModelError as err:
        raise PydanticCustomError(CONSTRUCTOR_RULE, "{message}", {"message": str(err)}) from None
