"""msgpack codec for the wire messages: a map carrying schema version, type name and fields.

Encoding walks a message's dataclass fields; decoding validates every field against its
type hint and its `bounds` metadata (ranges for numbers, lengths for strings, bytes and
lists) and raises `WireError`, and only `WireError`, on anything else.
"""

from __future__ import annotations

import dataclasses
import math
import reprlib
import types
import typing
from collections.abc import Callable
from functools import cache
from typing import Any, TypeVar

import msgpack

SCHEMA_VERSION = 2
"""The envelope's `v` the fleet writes; it goes up when a message's format changes (2: RobotState
lost its path to RobotPath and keeps 8 visits, not 32). A receiver takes a message of any
version from the one its type's format dates from (`message(since=...)`): an alert left in a
robot's outbox by the code before still reads, a RobotState of version 1 does not."""
MAX_MESSAGE_BYTES = 8 * 1024 * 1024
"""Largest payload accepted: a 640x480 JPEG plus 16-bit depth stays well under it."""

_VERSION_KEY = "v"
_TYPE_KEY = "t"
_BODY_KEY = "d"

M = TypeVar("M")


class WireError(ValueError):
    """A payload that is not a valid message of the expected kind."""


@dataclasses.dataclass(frozen=True)
class Bounds:
    """Validation limits attached to a field with `bounded(...)`.

    Attributes:
        lo: smallest allowed number (inclusive), or None.
        hi: largest allowed number (inclusive), or None.
        max_len: longest allowed str/bytes/list, or None.
    """

    lo: float | None = None
    hi: float | None = None
    max_len: int | None = None


def bounded(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    max_len: int | None = None,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with validation limits checked on decode."""
    return dataclasses.field(
        default=default,
        default_factory=default_factory,
        metadata={"bounds": Bounds(lo, hi, max_len)},
    )


_REGISTRY: dict[str, type] = {}
_SINCE: dict[str, int] = {}
"""Type name -> the schema version its current format dates from."""


def message(cls: type[M] | None = None, *, since: int = 1) -> Any:
    """Class decorator, `@message` or `@message(since=N)`: a frozen dataclass registered as a
    wire message under its name, whose format is that of schema version `since` on."""
    def register(c: type[M]) -> type[M]:
        dc = dataclasses.dataclass(frozen=True, kw_only=True)(c)
        if dc.__name__ in _REGISTRY:
            raise TypeError(f"duplicate message name {dc.__name__}")
        if not 1 <= since <= SCHEMA_VERSION:
            raise TypeError(f"{dc.__name__}: since={since} outside 1..{SCHEMA_VERSION}")
        _REGISTRY[dc.__name__], _SINCE[dc.__name__] = dc, since
        return dc

    return register if cls is None else register(cls)


def message_types() -> dict[str, type]:
    """Every registered message class by type name."""
    return dict(_REGISTRY)


def encode(msg: Any) -> bytes:
    """Encode a registered message as msgpack bytes."""
    name = type(msg).__name__
    if _REGISTRY.get(name) is not type(msg):
        raise WireError(f"{name} is not a registered wire message")
    return msgpack.packb(
        {_VERSION_KEY: SCHEMA_VERSION, _TYPE_KEY: name, _BODY_KEY: _to_wire(msg)},
        use_bin_type=True,
    )


def decode(data: bytes, expected: type[M] | None = None) -> M:
    """Decode and validate msgpack bytes.

    Args:
        data: the payload.
        expected: the message class the caller accepts; None accepts any registered one.

    Raises:
        WireError: for anything that is not a valid message (of the expected class).
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"payload must be bytes, got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise WireError(f"payload of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES}")
    try:
        raw = msgpack.unpackb(
            data, raw=False, strict_map_key=True, max_bin_len=MAX_MESSAGE_BYTES
        )
    except Exception as exc:  # msgpack raises many unrelated types on garbage
        raise WireError(f"not msgpack: {exc}") from None
    if not isinstance(raw, dict) or set(raw) != {_VERSION_KEY, _TYPE_KEY, _BODY_KEY}:
        raise WireError("not a wire envelope (expected keys v, t, d)")
    version = raw[_VERSION_KEY]
    if type(version) is not int or not 1 <= version <= SCHEMA_VERSION:  # not 1.0, True
        raise WireError(f"schema version {reprlib.repr(version)}, expected 1 .. {SCHEMA_VERSION}")
    cls = _REGISTRY.get(raw[_TYPE_KEY]) if isinstance(raw[_TYPE_KEY], str) else None
    if cls is None:
        raise WireError(f"unknown message type {reprlib.repr(raw[_TYPE_KEY])}")
    if version < _SINCE[cls.__name__]:
        raise WireError(f"{cls.__name__} of schema version {version}: its format is version "
                        f"{_SINCE[cls.__name__]}'s")
    if expected is not None and cls is not expected:
        raise WireError(f"got {cls.__name__}, expected {expected.__name__}")
    return _from_wire(cls, raw[_BODY_KEY], cls.__name__)


def _to_wire(msg: Any) -> dict[str, Any]:
    out = {}
    for name, convert in _encoders(type(msg)):
        value = getattr(msg, name)
        out[name] = convert(value) if convert else value
    return out


@cache
def _encoders(cls: type) -> tuple[tuple[str, Callable[[Any], Any] | None], ...]:
    """Per field, how to make it msgpack-ready; None where msgpack takes it as it is
    (numbers, strings, bytes, and lists or tuples of them)."""
    hints = typing.get_type_hints(cls)
    return tuple((f.name, _encoder(hints[f.name])) for f in dataclasses.fields(cls))


def _encoder(hint: Any) -> Callable[[Any], Any] | None:
    if dataclasses.is_dataclass(hint):
        return _to_wire
    args = [a for a in typing.get_args(hint) if a is not Ellipsis and a is not type(None)]
    inner = [_encoder(a) for a in args]
    if not any(inner):
        return None
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return lambda v: None if v is None else _to_wire(v)
    item = inner[0]
    return lambda v: [item(x) for x in v]


_DEFAULT_MAX_LEN = 4096
"""Lists and strings without explicit bounds are still capped, so no message can balloon."""

Validator = Callable[[Any], Any]


class _Invalid(Exception):
    """Raised inside validators; `path` grows as it unwinds, so the happy path builds no strings."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message
        self.path: list[str] = []


def _from_wire(cls: type, body: Any, path: str) -> Any:
    try:
        return _validator(cls)(body)
    except _Invalid as exc:
        raise WireError(f"{path}{''.join(reversed(exc.path))}: {exc.message}") from None


@cache
def _validator(hint: Any) -> Validator:
    """A function that checks (and converts) one decoded value of type `hint`; built once per type."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _union_validator(args)
    if origin is typing.Literal:
        def literal(value: Any) -> Any:
            if value not in args:
                raise _Invalid(f"{reprlib.repr(value)} not one of {list(args)}")
            return value
        return literal
    if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
        return _fixed_tuple_validator(tuple(_validator(a) for a in args))
    if origin in (list, tuple):
        return _list_validator(_validator(args[0]), as_tuple=origin is tuple)
    if dataclasses.is_dataclass(hint):
        return _dataclass_validator(hint)
    if hint in _SCALARS:
        return _SCALARS[hint]
    raise TypeError(f"unsupported field type {hint!r}")  # a bug in messages.py


def _number(value: Any) -> float:
    if type(value) is float:
        if not math.isfinite(value):
            raise _Invalid("not finite")
        return value
    if type(value) is int:
        return float(value)
    raise _Invalid(f"expected a number, got {type(value).__name__}")


def _integer(value: Any) -> int:
    if type(value) is not int:
        raise _Invalid(f"expected an integer, got {type(value).__name__}")
    return value


def _boolean(value: Any) -> bool:
    if type(value) is not bool:
        raise _Invalid("expected a boolean")
    return value


def _string(value: Any) -> str:
    if type(value) is not str:
        raise _Invalid("expected a string")
    if len(value) > _DEFAULT_MAX_LEN:
        raise _Invalid(f"string of {len(value)} characters is too long")
    return value


def _binary(value: Any) -> bytes:
    if type(value) is not bytes:
        raise _Invalid("expected bytes")
    return value


_SCALARS: dict[type, Validator] = {float: _number, int: _integer, bool: _boolean, str: _string, bytes: _binary}


def _union_validator(args: tuple[Any, ...]) -> Validator:
    optional = type(None) in args
    inner = [_validator(a) for a in args if a is not type(None)]

    def union(value: Any) -> Any:
        if value is None and optional:
            return None
        errors = []
        for check in inner:
            try:
                return check(value)
            except _Invalid as exc:
                errors.append(exc.message)
        raise _Invalid("; ".join(errors))
    return union


def _fixed_tuple_validator(items: tuple[Validator, ...]) -> Validator:
    n = len(items)
    if all(v is _number for v in items):  # points and poses: the hot case, one pass
        def numbers(value: Any) -> tuple[float, ...]:
            if type(value) is not list or len(value) != n:
                raise _Invalid(f"expected a list of {n} numbers")
            return tuple(map(_number, value))
        return numbers

    def fixed(value: Any) -> tuple[Any, ...]:
        if type(value) is not list:
            raise _Invalid("expected a list")
        if len(value) != n:
            raise _Invalid(f"expected {n} items, got {len(value)}")
        return tuple(_at(check, v, i) for i, (check, v) in enumerate(zip(items, value)))
    return fixed


def _list_validator(item: Validator, as_tuple: bool) -> Validator:
    def items(value: Any) -> list[Any] | tuple[Any, ...]:
        if type(value) is not list:
            raise _Invalid("expected a list")
        if len(value) > _DEFAULT_MAX_LEN * 16:
            raise _Invalid(f"{len(value)} items is too many")
        i = 0
        try:
            out = []
            for i, v in enumerate(value):
                out.append(item(v))
        except _Invalid as exc:
            exc.path.append(f"[{i}]")
            raise
        return tuple(out) if as_tuple else out
    return items


def _at(check: Validator, value: Any, index: int) -> Any:
    try:
        return check(value)
    except _Invalid as exc:
        exc.path.append(f"[{index}]")
        raise


def _dataclass_validator(cls: type) -> Validator:
    hints = typing.get_type_hints(cls)
    fields = [(f.name, _validator(hints[f.name]), f.metadata.get("bounds"),
               f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING)
              for f in dataclasses.fields(cls)]
    names = frozenset(name for name, *_ in fields)

    def instance(body: Any) -> Any:
        if type(body) is not dict:
            raise _Invalid("expected a map")
        if not names.issuperset(body):
            raise _Invalid(f"unknown fields {sorted(map(str, set(body) - names))}")
        kwargs = {}
        for name, check, bounds, required in fields:
            if name not in body:
                if required:
                    exc = _Invalid("missing")
                    exc.path.append(f".{name}")
                    raise exc
                continue
            try:
                value = check(body[name])
                if bounds is not None:
                    _check_bounds(bounds, value)
            except _Invalid as exc:
                exc.path.append(f".{name}")
                raise
            kwargs[name] = value
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:  # __post_init__ cross-field checks
            raise _Invalid(str(exc)) from None
    return instance


def _check_bounds(bounds: Bounds, value: Any) -> None:
    if bounds.max_len is not None and len(value) > bounds.max_len:
        raise _Invalid(f"length {len(value)} exceeds {bounds.max_len}")
    if bounds.lo is not None and value < bounds.lo:
        raise _Invalid(f"{value} below {bounds.lo}")
    if bounds.hi is not None and value > bounds.hi:
        raise _Invalid(f"{value} above {bounds.hi}")
