"""Who may act on the plant: per-sender secret keys, and HMAC signatures of BMS requests.

Every sender (a robot id, an operator id) has its own key. A key file (YAML or JSON) maps
sender ids to hex keys:

    keys:
      g1_0: 3f9d...   # 16 to 64 bytes, 32 to 128 hex digits

A request's signature is HMAC-SHA256, under the sender's key, of its canonical encoding: the
msgpack array ["safeguard.bms/1", request_id, sender, action, target, value, stamp], floats
always as float 64, so that any msgpack library reproduces it byte for byte.

    python -m shared.signing keygen --out keys.yaml g1_0 g1_1 op_ada   # for the BMS
    python -m shared.signing extract keys.yaml g1_0 --out g1_0.yaml     # for robot g1_0 alone
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import hmac
import logging
import os
import re
import secrets
import stat
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import msgpack
import yaml

from shared.messages import BmsRequest, check_id

log = logging.getLogger(__name__)

DOMAIN = "safeguard.bms/1"
"""First item of the canonical encoding: a signature for anything else never verifies here."""
MIN_KEY_BYTES, MAX_KEY_BYTES = 16, 64
NEW_KEY_BYTES = 32
MAX_KEY_FILE_BYTES = 1 << 20
_HEX = re.compile(r"^[0-9a-fA-F]+$")


class KeyFileError(ValueError):
    """A key file that cannot be read or is not a valid key file."""


def canonical(request: BmsRequest) -> bytes:
    """The bytes a request's signature covers: every field but `signature`, in field order."""
    values = [getattr(request, f.name) for f in dataclasses.fields(request) if f.name != "signature"]
    return msgpack.packb([DOMAIN, *(float(v) if isinstance(v, float) else v for v in values)],
                         use_bin_type=True)


def signature(request: BmsRequest, key: bytes) -> str:
    """HMAC-SHA256 of the request's canonical encoding under `key`, lower-case hex."""
    return hmac.new(key, canonical(request), hashlib.sha256).hexdigest()


def sign(request: BmsRequest, key: bytes) -> BmsRequest:
    """The request with its `signature` set for `key` (whatever signature it had)."""
    return dataclasses.replace(request, signature=signature(request, key))


def verify(request: BmsRequest, key: bytes) -> bool:
    """Whether the request carries the signature `key` gives it (compared in constant time)."""
    return hmac.compare_digest(signature(request, key), request.signature)


# ---------------------------------------------------------------- key files


def parse_keys(text: str, source: str = "<keys>") -> dict[str, bytes]:
    """Sender id -> key from a key file's text (YAML or JSON).

    Raises:
        KeyFileError: naming the file and what is wrong with it.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise KeyFileError(f"{source}: not YAML or JSON: {exc}") from None
    if not isinstance(data, dict) or set(data) != {"keys"}:
        raise KeyFileError(f"{source}: expected a mapping with the one field 'keys'")
    entries = data["keys"]
    if not isinstance(entries, dict) or not entries:
        raise KeyFileError(f"{source}: 'keys' must map sender ids to hex keys, and name at least one")
    keys: dict[str, bytes] = {}
    for sender, value in entries.items():
        where = f"{source}: keys.{sender}"
        if not isinstance(sender, str):  # YAML reads `on`, `1` or `null` as no string
            raise KeyFileError(f"{where}: a sender id must be a string (quote it)")
        try:
            check_id(sender, "sender")
        except ValueError as exc:
            raise KeyFileError(f"{where}: {exc}") from None
        if not isinstance(value, str) or not _HEX.match(value) or len(value) % 2:
            raise KeyFileError(f"{where}: the key must be a string of hex digit pairs (quote it)")
        if not MIN_KEY_BYTES <= len(value) // 2 <= MAX_KEY_BYTES:
            raise KeyFileError(f"{where}: the key has {len(value) // 2} bytes, "
                               f"must have {MIN_KEY_BYTES} to {MAX_KEY_BYTES}")
        keys[sender] = bytes.fromhex(value)
    return keys


def load_keys(path: str | Path) -> dict[str, bytes]:
    """Sender id -> key from a key file; warns when others may read it.

    Raises:
        KeyFileError: the file is missing, unreadable, too large or invalid.
    """
    path = Path(path)
    try:
        info = path.stat()
        if info.st_size > MAX_KEY_FILE_BYTES:
            raise KeyFileError(f"{path}: larger than {MAX_KEY_FILE_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"{path}: {exc}") from None
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        log.warning("key file %s is open to others (mode %o): chmod 600 it", path, stat.S_IMODE(info.st_mode))
    return parse_keys(text, str(path))


def key_of(path: str | Path, sender: str) -> bytes:
    """The one sender's key from a key file (KeyFileError when it has none)."""
    keys = load_keys(path)
    if sender not in keys:
        raise KeyFileError(f"{path}: no key for {sender!r}")
    return keys[sender]


def new_keys(senders: Iterable[str]) -> dict[str, bytes]:
    """A fresh random key for each sender (from `secrets`: keys are never seeded)."""
    out = {}
    for sender in senders:
        check_id(sender, "sender")
        out[sender] = secrets.token_bytes(NEW_KEY_BYTES)
    return out


def write_keys(path: str | Path, keys: Mapping[str, bytes]) -> None:
    """Write a key file readable by its owner alone (mode 0600), replacing any file there."""
    path = Path(path)
    text = "# SafeGuard BMS key file: sender id -> HMAC-SHA256 key (hex). Keep it secret.\n"
    text += yaml.safe_dump({"keys": {s: k.hex() for s, k in keys.items()}}, sort_keys=True)
    parse_keys(text, str(path))  # never write a file we would refuse to read
    tmp = path.with_name(f".{path.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m shared.signing keygen|extract ...`: write key files; returns the exit status."""
    p = argparse.ArgumentParser(prog="python -m shared.signing", description="BMS key files.")
    sub = p.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("keygen", help="write a key file with a fresh key for each sender")
    gen.add_argument("senders", nargs="+", metavar="ID", help="robot or operator ids")
    one = sub.add_parser("extract", help="write a key file with one sender's key from another")
    one.add_argument("keys", type=Path, help="the key file holding it")
    one.add_argument("sender", metavar="ID")
    for cmd in (gen, one):
        cmd.add_argument("--out", required=True, type=Path, help="the key file to write (mode 0600)")
        cmd.add_argument("--force", action="store_true", help="replace an existing file")
    args = p.parse_args(argv)
    if args.out.exists() and not args.force:
        p.error(f"{args.out} exists (--force replaces it)")
    try:
        keys = (new_keys(args.senders) if args.command == "keygen"
                else {args.sender: key_of(args.keys, args.sender)})
        write_keys(args.out, keys)
    except ValueError as exc:  # a bad id, or a key file we cannot use
        p.error(str(exc))
    except OSError as exc:
        print(f"shared.signing: {exc}", file=sys.stderr)
        return 1
    print(f"wrote keys for {', '.join(keys)} to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
