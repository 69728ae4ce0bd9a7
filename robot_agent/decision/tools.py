"""The @tool machinery of the decision layer (after smolagents' `@tool`).

A tool is a typed function `fn(ctx: ToolContext, **arguments) -> dict`; `@tool(category)`
reads its JSON schema from the signature and the Google docstring (the summary, the `Args:`
section, the `Returns:` section), so the schema a language model sees and the function
cannot drift apart. Argument types: str, int, float, bool, `Literal[...]` of strings, any of
them `| None` (defaulting to None), and `Annotated[..., Range(lo, hi)]` / `MaxLen(n)` bounds.

Calling a tool never raises: arguments that do not fit its schema, a `ToolError` the tool
raises for the reasoner to read ("suppression foam_a offline"), and any bug in the tool come
back as a failed `ToolResult` whose text the reasoner reads as the observation (smolagents'
AgentToolExecutionError pattern). The helpers at the end shape what tools return.
"""

from __future__ import annotations

import inspect
import json
import logging
import math
import re
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

log = logging.getLogger(__name__)

CATEGORIES = ("perception", "reasoning", "knowledge", "actuation")
_JSON_TYPES = {str: "string", int: "integer", float: "number", bool: "boolean"}
_REQUIRED = inspect.Parameter.empty


class ToolError(Exception):
    """A tool could not do what was asked; the message is written for the reasoner to read."""


class ArgumentError(ToolError):
    """Arguments that do not fit a tool's schema."""


@dataclass(frozen=True)
class Range:
    """Inclusive bounds of a number argument: `Annotated[float, Range(0.0, 1.0)]`."""

    lo: float
    hi: float


@dataclass(frozen=True)
class MaxLen:
    """Longest string argument: `Annotated[str, MaxLen(512)]`."""

    n: int


@dataclass(frozen=True)
class Param:
    """One argument of a tool, as its schema describes it."""

    name: str
    json_type: str
    description: str
    default: Any = _REQUIRED
    enum: tuple[str, ...] | None = None
    nullable: bool = False
    bounds: Range | None = None
    max_len: int | None = None

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED

    def schema(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": [self.json_type, "null"] if self.nullable else self.json_type,
                               "description": self.description}
        if self.enum is not None:
            out["enum"] = list(self.enum)
        if self.bounds is not None:
            out["minimum"], out["maximum"] = self.bounds.lo, self.bounds.hi
        if self.max_len is not None:
            out["maxLength"] = self.max_len
        if not self.required:
            out["default"] = self.default
        return out

    def check(self, value: Any) -> Any:
        """The value, coerced where lossless (3.0 for an integer); ArgumentError if it does not fit."""
        if value is None:
            if self.nullable:
                return None
            raise ArgumentError(f"argument {self.name!r} may not be null")
        if self.json_type == "integer" and isinstance(value, float) and value.is_integer():
            value = int(value)
        ok = {"string": isinstance(value, str), "boolean": isinstance(value, bool),
              "integer": isinstance(value, int) and not isinstance(value, bool),
              "number": isinstance(value, (int, float)) and not isinstance(value, bool)}[self.json_type]
        if not ok:
            raise ArgumentError(f"argument {self.name!r} must be {self.json_type}, got {value!r}")
        if self.json_type == "number":
            value = float(value)
            if not math.isfinite(value):
                raise ArgumentError(f"argument {self.name!r} must be finite, got {value!r}")
        if self.enum is not None and value not in self.enum:
            raise ArgumentError(f"argument {self.name!r} must be one of {list(self.enum)}, got {value!r}")
        if self.bounds is not None and not self.bounds.lo <= value <= self.bounds.hi:
            raise ArgumentError(f"argument {self.name!r} must lie in [{self.bounds.lo:g}, {self.bounds.hi:g}], "
                                f"got {value!r}")
        if self.max_len is not None and len(value) > self.max_len:
            raise ArgumentError(f"argument {self.name!r} is longer than {self.max_len} characters")
        return value


@dataclass(frozen=True)
class ToolResult:
    """What a tool call gave: its data (JSON-able) or the error the reasoner reads."""

    ok: bool
    data: Mapping[str, Any] = field(default_factory=dict)
    error: str = ""

    @property
    def text(self) -> str:
        """The observation as the reasoner reads it: compact JSON, or "error: ..."."""
        return json.dumps(self.data, separators=(",", ":")) if self.ok else f"error: {self.error}"


@dataclass(frozen=True)
class Tool:
    """A registered tool: its schema and the function behind it."""

    name: str
    category: str
    description: str
    returns: str
    params: tuple[Param, ...]
    fn: Callable[..., Mapping[str, Any]]

    def schema(self) -> dict[str, Any]:
        """The OpenAI-style function schema (`tools` of /v1/chat/completions)."""
        return {"type": "function", "function": {
            "name": self.name,
            "description": f"{self.description} Returns: {self.returns}",
            "parameters": {"type": "object", "properties": {p.name: p.schema() for p in self.params},
                           "required": [p.name for p in self.params if p.required],
                           "additionalProperties": False}}}

    def validate(self, arguments: Any) -> dict[str, Any]:
        """Arguments checked against the schema, defaults filled in; ArgumentError otherwise."""
        if not isinstance(arguments, Mapping) or not all(isinstance(k, str) for k in arguments):
            raise ArgumentError(f"{self.name} takes a JSON object of arguments, got {arguments!r:.80}")
        names = [p.name for p in self.params]
        unknown = sorted(set(arguments) - set(names))
        if unknown:
            raise ArgumentError(f"{self.name} has no argument {unknown[0]!r}; it takes {names or 'none'}")
        out = {}
        for p in self.params:
            if p.name in arguments:
                out[p.name] = p.check(arguments[p.name])
            elif p.required:
                raise ArgumentError(f"{self.name} needs argument {p.name!r}")
            else:
                out[p.name] = p.default
        return out

    def __call__(self, ctx: Any, arguments: Any) -> ToolResult:
        """Run the tool; every failure comes back as a failed result, never as an exception."""
        try:
            data = self.fn(ctx, **self.validate(arguments))
            json.dumps(data, allow_nan=False)  # the reasoner must be able to read it
        except ToolError as exc:
            return ToolResult(False, error=str(exc))
        except Exception as exc:  # a bug in a tool must not stop the robot
            log.exception("tool %s failed", self.name)
            return ToolResult(False, error=f"{self.name} failed: {type(exc).__name__}: {exc}")
        return ToolResult(True, data)


def tool(category: str) -> Callable[[Callable[..., Mapping[str, Any]]], Tool]:
    """Register a typed function as a tool of `category`; its name must start with the category.

    Raises:
        TypeError: at import time, for a name, annotation or docstring the schema cannot come from.
    """
    if category not in CATEGORIES:
        raise TypeError(f"tool category {category!r} not one of {CATEGORIES}")

    def wrap(fn: Callable[..., Mapping[str, Any]]) -> Tool:
        name = fn.__name__
        if not name.startswith(f"{category}_"):
            raise TypeError(f"tool {name} must be named {category}_...")
        summary, args, returns = parse_docstring(inspect.getdoc(fn) or "")
        if not summary or not returns:
            raise TypeError(f"tool {name} needs a docstring summary and a Returns: section")
        hints = typing.get_type_hints(fn, include_extras=True)
        signature = list(inspect.signature(fn).parameters.values())
        if not signature or signature[0].name != "ctx":
            raise TypeError(f"tool {name} must take ctx first")
        params = []
        for p in signature[1:]:
            if p.name not in args:
                raise TypeError(f"tool {name}: argument {p.name!r} is not described under Args:")
            params.append(_param(name, p, hints.get(p.name), args[p.name]))
        extra = set(args) - {p.name for p in params}
        if extra:
            raise TypeError(f"tool {name}: Args: describes {sorted(extra)}, which it does not take")
        return Tool(name, category, summary, returns, tuple(params), fn)

    return wrap


def _param(tool_name: str, p: inspect.Parameter, hint: Any, description: str) -> Param:
    """A Param from an annotation: base type, Literal enum, `| None`, Annotated bounds."""
    bounds, max_len, nullable, enum = None, None, False, None
    while typing.get_origin(hint) in (typing.Annotated, typing.Union, types.UnionType):
        if typing.get_origin(hint) is typing.Annotated:
            hint, *meta = typing.get_args(hint)
            bounds = next((m for m in meta if isinstance(m, Range)), bounds)
            max_len = next((m.n for m in meta if isinstance(m, MaxLen)), max_len)
            continue
        members = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(members) != 1:
            break  # a real union of types: unsupported below
        nullable, hint = True, members[0]
    if typing.get_origin(hint) is Literal:
        enum = typing.get_args(hint)
        if not all(isinstance(v, str) for v in enum):
            raise TypeError(f"tool {tool_name}: {p.name}: only Literal strings are supported")
        hint = str
    if hint not in _JSON_TYPES:
        raise TypeError(f"tool {tool_name}: {p.name}: unsupported annotation {hint!r}")
    if nullable and p.default is not None:
        raise TypeError(f"tool {tool_name}: {p.name}: an optional argument defaults to None")
    return Param(p.name, _JSON_TYPES[hint], description, p.default, enum, nullable, bounds, max_len)


_SECTION = re.compile(r"^(Args|Arguments|Returns|Raises|Example|Examples|Note|Notes):\s*$")
_ARG = re.compile(r"^(\w+)(?:\s*\([^)]*\))?:\s*(.*)$")


def parse_docstring(doc: str) -> tuple[str, dict[str, str], str]:
    """(summary, {argument: description}, returns) of a Google-style docstring.

    The summary is every line before the first section, joined; an argument's description
    runs on over lines indented deeper than its name.
    """
    summary: list[str] = []
    args: dict[str, str] = {}
    returns: list[str] = []
    section, current = None, None
    for raw in doc.splitlines():
        line = raw.strip()
        header = _SECTION.match(line)
        if header and raw == raw.lstrip():
            section, current = header.group(1), None
        elif section is None:
            summary.append(line)
        elif section in ("Args", "Arguments") and line:
            m = _ARG.match(line)
            if m and len(raw) - len(raw.lstrip()) <= 4:
                current = m.group(1)
                args[current] = m.group(2)
            elif current is not None:
                args[current] = f"{args[current]} {line}".strip()
        elif section == "Returns" and line:
            returns.append(line)
    return " ".join(s for s in summary if s), args, " ".join(returns)


# ---------------------------------------------------------------- what tools return


def rounded(value: float, digits: int = 2) -> float:
    """A float for an observation: a reasoner reads centimetres, not 17 digits."""
    return round(float(value), digits)


def xy_list(p: Sequence[float], digits: int = 2) -> list[float]:
    return [rounded(v, digits) for v in p]


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    """Horizontal distance between two points, metres."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


T = TypeVar("T")


def by_id(items: Sequence[T], ident: str, what: str) -> T:
    """The item whose `id` is `ident`; ToolError naming the ids there are."""
    for item in items:
        if item.id == ident:
            return item
    raise ToolError(f"no {what} {ident!r} (known: {[i.id for i in items]})")
