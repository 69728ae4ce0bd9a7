"""BMS request signatures and key files (shared/signing.py)."""

from __future__ import annotations

import dataclasses
import logging
import re
import stat
from pathlib import Path

import msgpack
import pytest

from shared.codec import decode, encode
from shared.messages import BmsRequest
from shared.signing import (
    KeyFileError,
    canonical,
    key_of,
    load_keys,
    main,
    new_keys,
    parse_keys,
    sign,
    verify,
    write_keys,
)

REPO = Path(__file__).resolve().parents[2]
KEY = bytes(range(32))
REQUEST = BmsRequest(request_id="g1_0-7", sender="g1_0", action="valve_setpoint", target="valve_oil_01",
                     value=0.65, stamp=123.25)


def test_a_signed_request_verifies_and_its_signature_is_lower_case_hex() -> None:
    signed = sign(REQUEST, KEY)
    assert re.fullmatch(r"[0-9a-f]{64}", signed.signature)
    assert verify(signed, KEY)
    assert canonical(signed) == canonical(REQUEST)  # the signature does not sign itself


@pytest.mark.parametrize("change", [
    {"request_id": "g1_0-8"}, {"sender": "g1_1"}, {"action": "valve_reset"}, {"target": "valve_oil_02"},
    {"value": 0.66}, {"stamp": 123.3},
])
def test_changing_any_signed_field_breaks_the_signature(change: dict) -> None:
    tampered = dataclasses.replace(sign(REQUEST, KEY), **change)
    assert not verify(tampered, KEY)


def test_wrong_key_missing_or_mangled_signature_do_not_verify() -> None:
    signed = sign(REQUEST, KEY)
    assert not verify(signed, bytes(32))
    assert not verify(REQUEST, KEY)  # unsigned
    assert not verify(dataclasses.replace(signed, signature=signed.signature.upper()), KEY)
    assert not verify(dataclasses.replace(signed, signature=signed.signature[:-1]), KEY)


def test_whole_numbers_sent_as_msgpack_integers_sign_as_floats() -> None:
    signed = sign(dataclasses.replace(REQUEST, value=1.0, stamp=40.0), KEY)
    body = {f.name: getattr(signed, f.name) for f in dataclasses.fields(signed)}
    wire = msgpack.packb({"v": 1, "t": "BmsRequest", "d": {**body, "value": 1, "stamp": 40}})
    assert verify(decode(wire, BmsRequest), KEY)
    assert verify(decode(encode(signed), BmsRequest), KEY)


def _protocol_example() -> dict:
    text = (REPO / "docs" / "PROTOCOL.md").read_text(encoding="utf-8")
    blocks = [b for b in re.findall(r"^```python\n(.*?)^```", text, re.S | re.M) if "def sign_request" in b]
    assert len(blocks) == 1, "PROTOCOL.md lost its BMS signing example"
    namespace: dict = {"__name__": "protocol_example"}
    exec(compile(blocks[0], "PROTOCOL.md BMS example", "exec"), namespace)  # noqa: S102 - our own docs
    return namespace


def test_the_protocol_example_signs_as_the_fleet_does() -> None:
    example = _protocol_example()
    payload = example["bms_request"]("op_ada", KEY, 12, "valve_reset", "valve_oil_01", 0, 99)
    request = decode(payload, BmsRequest)
    assert request.request_id == "op_ada-12" and request.stamp == 99.0
    assert verify(request, KEY)
    assert example["sign_request"](dataclasses.asdict(REQUEST), KEY) == sign(REQUEST, KEY).signature


# ---------------------------------------------------------------- key files


def test_written_keys_read_back_and_only_the_owner_may_read_them(tmp_path: Path) -> None:
    keys = new_keys(["g1_0", "g1_1", "op_ada"])
    assert len(set(keys.values())) == 3 and all(len(k) == 32 for k in keys.values())
    path = tmp_path / "keys.yaml"
    write_keys(path, keys)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_keys(path) == keys
    assert key_of(path, "g1_1") == keys["g1_1"]
    with pytest.raises(KeyFileError, match="no key for 'g1_9'"):
        key_of(path, "g1_9")


def test_a_json_key_file_reads_too() -> None:
    assert parse_keys('{"keys": {"g1_0": "' + "ab" * 16 + '"}}') == {"g1_0": b"\xab" * 16}


@pytest.mark.parametrize(("text", "problem"), [
    ("- g1_0\n", "one field 'keys'"),
    ("keys: {g1_0: " + "ab" * 16 + "}\nextra: 1\n", "one field 'keys'"),
    ("keys: {}\n", "at least one"),
    ("keys: {g1_0: zz" + "ab" * 16 + "}\n", "hex digit pairs"),
    ("keys: {g1_0: a" + "ab" * 16 + "}\n", "hex digit pairs"),
    ("keys: {g1_0: " + "1" * 40 + "}\n", "hex digit pairs"),  # YAML reads it as a number
    ("keys: {g1_0: " + "ab" * 15 + "}\n", "15 bytes"),
    ("keys: {g1_0: " + "ab" * 65 + "}\n", "65 bytes"),
    ("keys: {'g1 0': " + "ab" * 16 + "}\n", "sender"),
    ("keys: {on: " + "ab" * 16 + "}\n", "must be a string"),
    ("keys: [\n", "not YAML"),
])
def test_a_bad_key_file_is_refused_with_the_reason(text: str, problem: str) -> None:
    with pytest.raises(KeyFileError, match=re.escape(problem)):
        parse_keys(text, "bad.yaml")


def test_a_missing_file_is_a_key_file_error_and_an_open_one_a_warning(tmp_path: Path,
                                                                      caplog: pytest.LogCaptureFixture) -> None:
    with pytest.raises(KeyFileError, match="nope.yaml"):
        load_keys(tmp_path / "nope.yaml")
    path = tmp_path / "open.yaml"
    path.write_text("keys: {g1_0: '" + "ab" * 16 + "'}\n")
    path.chmod(0o644)
    with caplog.at_level(logging.WARNING, logger="shared.signing"):
        assert load_keys(path) == {"g1_0": b"\xab" * 16}
    assert "chmod 600" in caplog.text


def test_keygen_writes_fresh_keys_and_keeps_an_existing_file(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "keys.yaml"
    assert main(["keygen", "--out", str(out), "g1_0", "op_ada"]) == 0
    first = load_keys(out)
    assert set(first) == {"g1_0", "op_ada"}
    with pytest.raises(SystemExit):
        main(["keygen", "--out", str(out), "g1_0"])
    assert "exists" in capsys.readouterr().err
    assert main(["keygen", "--out", str(out), "--force", "g1_0"]) == 0
    assert set(load_keys(out)) == {"g1_0"} and load_keys(out)["g1_0"] != first["g1_0"]
    with pytest.raises(SystemExit):
        main(["keygen", "--out", str(tmp_path / "k2.yaml"), "bad id"])


def test_extract_gives_a_robot_its_own_key_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    everyone = tmp_path / "keys.yaml"
    assert main(["keygen", "--out", str(everyone), "g1_0", "g1_1", "op_ada"]) == 0
    assert main(["extract", str(everyone), "g1_1", "--out", str(tmp_path / "g1_1.yaml")]) == 0
    assert load_keys(tmp_path / "g1_1.yaml") == {"g1_1": load_keys(everyone)["g1_1"]}
    with pytest.raises(SystemExit):
        main(["extract", str(everyone), "g1_9", "--out", str(tmp_path / "g1_9.yaml")])
    assert "no key for 'g1_9'" in capsys.readouterr().err and not (tmp_path / "g1_9.yaml").exists()


def test_the_documented_key_files_are_valid() -> None:
    assert set(load_keys(REPO / "deploy" / "bms_keys.example.yaml")) == {"g1_0", "g1_1", "g1_2", "op_ada"}
    text = (REPO / "docs" / "PROTOCOL.md").read_text(encoding="utf-8")
    section = text.split("### Authentication and the key file", 1)[1]
    example = re.search(r"^```yaml\n(.*?)^```", section, re.S | re.M)
    assert example and set(parse_keys(example.group(1), "PROTOCOL.md")) == {"g1_0", "op_ada"}
