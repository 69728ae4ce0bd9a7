"""msgpack codec for the wire messages: a map carrying schema version, type name and fields.

Encoding walks a message's dataclass fields; decoding validates every field against its
type hint and its `bounds` metadata (ranges for numbers, lengths for strings, bytes and
lists) and raises `WireError`, and only `WireError`, on anything else.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from functools import cache
from typing import Any, TypeVar

import msgpack

SCHEMA_VERSION = 1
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


def message(cls: type[M]) -> type[M]:
    """Class decorator: a frozen dataclass registered as a wire message under its name."""
    dc = dataclasses.dataclass(frozen=True, kw_only=True)(cls)
    if dc.__name__ in _REGISTRY:
        raise TypeError(f"duplicate message name {dc.__name__}")
    _REGISTRY[dc.__name__] = dc
    return dc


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
    if raw[_VERSION_KEY] != SCHEMA_VERSION:
        raise WireError(f"schema version {raw[_VERSION_KEY]!r}, expected {SCHEMA_VERSION}")
    cls = _REGISTRY.get(raw[_TYPE_KEY]) if isinstance(raw[_TYPE_KEY], str) else None
    if cls is None:
        raise WireError(f"unknown message type {raw[_TYPE_KEY]!r}")
    if expected is not None and cls is not expected:
        raise WireError(f"got {cls.__name__}, expected {expected.__name__}")
    return _from_wire(cls, raw[_BODY_KEY], cls.__name__)


def _to_wire(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _to_wire(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_to_wire(v) for v in value]
    return value


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _from_wire(cls: type, body: Any, path: str) -> Any:
    if not isinstance(body, dict):
        raise WireError(f"{path}: expected a map")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(body) - set(fields)
    if unknown:
        raise WireError(f"{path}: unknown fields {sorted(map(str, unknown))}")
    hints = _hints(cls)
    kwargs = {}
    for name, f in fields.items():
        where = f"{path}.{name}"
        if name not in body:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise WireError(f"{where}: missing")
            continue
        value = _check(hints[name], body[name], where)
        _check_bounds(f.metadata.get("bounds"), value, where)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # __post_init__ cross-field checks
        raise WireError(f"{path}: {exc}") from None


def _check_bounds(bounds: Bounds | None, value: Any, where: str) -> None:
    if bounds is None:
        return
    if bounds.max_len is not None and len(value) > bounds.max_len:
        raise WireError(f"{where}: length {len(value)} exceeds {bounds.max_len}")
    if bounds.lo is not None and value < bounds.lo:
        raise WireError(f"{where}: {value} below {bounds.lo}")
    if bounds.hi is not None and value > bounds.hi:
        raise WireError(f"{where}: {value} above {bounds.hi}")


_DEFAULT_MAX_LEN = 4096
"""Lists and strings without explicit bounds are still capped, so no message can balloon."""


def _check(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        errors = []
        for a in inner:
            try:
                return _check(a, value, where)
            except WireError as exc:
                errors.append(str(exc))
        raise WireError("; ".join(errors))
    if origin is typing.Literal:
        if value not in args:
            raise WireError(f"{where}: {value!r} not one of {list(args)}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, list):
            raise WireError(f"{where}: expected a list")
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise WireError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_check(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        if len(value) > _DEFAULT_MAX_LEN * 16:
            raise WireError(f"{where}: {len(value)} items is too many")
        items = [_check(args[0], v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if dataclasses.is_dataclass(hint):
        return _from_wire(hint, value, where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise WireError(f"{where}: expected a number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise WireError(f"{where}: not finite")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise WireError(f"{where}: expected an integer, got {type(value).__name__}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise WireError(f"{where}: expected a boolean")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise WireError(f"{where}: expected a string")
        if len(value) > _DEFAULT_MAX_LEN:
            raise WireError(f"{where}: string of {len(value)} characters is too long")
        return value
    if hint is bytes:
        if not isinstance(value, bytes):
            raise WireError(f"{where}: expected bytes")
        return value
    raise TypeError(f"{where}: unsupported field type {hint!r}")  # a bug in messages.py
