"""Tests of mavlink_dialect: generation, caching, round trips and golden bytes."""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import mavlink_dialect as md

OUR_IDS = range(45000, 45100)
OUR_MESSAGES = ("FL_HELLO", "FL_SNAP_FF", "FL_DISTURBANCE", "FL_VEHICLE_STATE", "SIM_TRUTH",
                "FL_ATTITUDE_TARGET", "FL_COMMAND", "FL_COMMAND_ACK")
REPO = Path(__file__).resolve().parents[1]


def _xml_messages() -> list[ET.Element]:
    return ET.parse(md.XML_PATH).getroot().findall("./messages/message")


def _random_value(ftype: str, rng: np.random.Generator) -> int | float:
    if ftype == "float":
        return float(rng.normal(scale=10.0))
    bits = {"uint8_t": 8, "uint16_t": 16, "uint32_t": 32, "uint64_t": 64}[ftype]
    return int(rng.integers(0, 2**bits - 1, dtype=np.uint64, endpoint=True))


def test_module_identity() -> None:
    mod = md.dialect()
    assert mod.DIALECT == "quadfl"
    assert mod.WIRE_PROTOCOL_VERSION == "2.0"
    assert sys.modules[md.MODULE_NAME] is mod
    assert md.dialect() is mod


def test_xml_lists_exactly_our_messages_in_private_range() -> None:
    mod = md.dialect()
    msgs = {m.get("name"): int(m.get("id")) for m in _xml_messages()}
    assert set(msgs) == set(OUR_MESSAGES)
    for name, msgid in msgs.items():
        assert msgid in OUR_IDS, name
        assert mod.mavlink_map[msgid].msgname == name


def test_every_field_documented_with_unit_or_frame() -> None:
    unit_or_frame = re.compile(r"\b(ENU|FLU|NED|FRD)\b")
    for msg in _xml_messages():
        assert (msg.findtext("description") or "").strip(), msg.get("name")
        for field in msg.findall("field"):
            where = f"{msg.get('name')}.{field.get('name')}"
            desc = (field.text or "").strip()
            assert desc, f"{where} has no description"
            if field.get("type", "").startswith("float"):
                assert field.get("units") or unit_or_frame.search(desc), f"{where}: no unit or frame"


@pytest.mark.parametrize("name", OUR_MESSAGES)
def test_round_trip_through_bytes(name: str) -> None:
    mod = md.dialect()
    cls = getattr(mod, f"MAVLink_{name.lower()}_message")
    rng = np.random.default_rng(sum(map(ord, name)))
    kwargs: dict[str, object] = {}
    for fname, ftype, alen in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths, strict=True):
        if alen:
            kwargs[fname] = [_random_value(ftype, rng) for _ in range(alen)]
        else:
            kwargs[fname] = _random_value(ftype, rng)
    tx = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    rx = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    packet = cls(**kwargs).pack(tx)
    msgs = rx.parse_buffer(packet)
    assert msgs is not None and len(msgs) == 1
    (msg,) = msgs
    assert msg.get_type() == name
    assert (msg.get_srcSystem(), msg.get_srcComponent()) == (md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        got, sent = getattr(msg, fname), kwargs[fname]
        if ftype == "float":
            np.testing.assert_array_equal(
                np.asarray(got, np.float32), np.asarray(sent, np.float32), err_msg=fname
            )
        else:
            assert got == sent, fname


def test_new_mavlink_is_robust_and_stamped() -> None:
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    assert mav.robust_parsing
    assert (mav.srcSystem, mav.srcComponent) == (200, 26)
    bad = mav.parse_buffer(b"\x00\x01\x02")
    assert bad is not None and bad[0].get_type() == "BAD_DATA"


def test_component_ids_match_common_xml() -> None:
    mod = md.dialect()
    assert md.VEHICLE_COMPID == mod.MAV_COMP_ID_AUTOPILOT1
    assert md.TRUTH_COMPID == mod.MAV_COMP_ID_USER1
    assert md.GROUND_COMPID == mod.MAV_COMP_ID_USER2
    # not a ground station's ids (QGroundControl, Mission Planner 255/190, MAVProxy 255/230, MAVSDK 245/190)
    assert not 245 <= md.GROUND_SYSID <= 255 and md.GROUND_COMPID not in (190, 230)


# --- Golden bytes -------------------------------------------------------------
#
# FL_SNAP_FF(time_usec=1_000_000, s_ff=[0.5, -1.0, 2.0], psi=0.25,
# psi_dot=-0.125, psi_ddot=1.5) packed with seq=42 by (255, 190).  All floats
# are exact in float32, so the bytes are deterministic.  Derivation (the same
# steps are executed by test_golden_bytes_rebuilt_from_the_spec):
#   header  fd 20 00 00 2a ff be c9 af 00 : magic 0xFD, payload length 32,
#           incompat 0, compat 0, seq 42, sysid 255, compid 190, msgid 45001
#           as 24-bit little-endian (0x00AFC9);
#   payload 40 42 0f 00 00 00 00 00 : uint64 time_usec 1e6, little-endian,
#           then the float32s s_ff[0..2], psi, psi_dot, psi_ddot (mavgen sorts
#           fields by type size, stable; here that is the XML order);
#           no trailing zero byte, so MAVLink 2 truncates nothing;
#   crc     CRC-16/MCRF4XX (X.25) over header[1:] + payload + CRC_EXTRA,
#           little-endian; CRC_EXTRA = 253 from the message's name and fields.
GOLDEN_FL_SNAP_FF = bytes.fromhex(
    "fd2000002affbec9af00"
    "40420f0000000000"
    "0000003f000080bf00000040"
    "0000803e000000be0000c03f"
    "fdbd"
)
GOLDEN_KWARGS = dict(time_usec=1_000_000, s_ff=[0.5, -1.0, 2.0], psi=0.25, psi_dot=-0.125, psi_ddot=1.5)


def _x25(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX as the MAVLink guide defines it (independent of pymavlink)."""
    for b in data:
        tmp = (b ^ crc) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _crc_extra(msg: ET.Element) -> int:
    """CRC_EXTRA per the MAVLink guide: name, then wire-ordered 'type name ' (+ array length)."""
    fields = []
    for f in msg.findall("field"):
        m = re.fullmatch(r"(\w+)(?:\[(\d+)\])?", f.get("type", ""))
        assert m
        fields.append((m.group(1), f.get("name"), int(m.group(2) or 0)))
    size = {"uint64_t": 8, "int64_t": 8, "double": 8, "float": 4, "uint32_t": 4, "int32_t": 4}
    fields.sort(key=lambda f: -size.get(f[0], 2 if "16" in f[0] else 1))  # stable
    crc = _x25((msg.get("name") + " ").encode())
    for ftype, fname, alen in fields:
        crc = _x25(f"{ftype} {fname} ".encode(), crc)
        if alen:
            crc = _x25(bytes([alen]), crc)
    return (crc & 0xFF) ^ (crc >> 8)


def test_golden_bytes_fl_snap_ff() -> None:
    mod = md.dialect()
    mav = md.new_mavlink(255, 190)        # the golden bytes' ids (the ground's before issue 12)
    mav.seq = 42
    assert mod.MAVLink_fl_snap_ff_message(**GOLDEN_KWARGS).pack(mav) == GOLDEN_FL_SNAP_FF


def test_golden_bytes_rebuilt_from_the_spec() -> None:
    (xml_msg,) = [m for m in _xml_messages() if m.get("name") == "FL_SNAP_FF"]
    crc_extra = _crc_extra(xml_msg)
    assert crc_extra == md.dialect().MAVLink_fl_snap_ff_message.crc_extra == 253
    g = GOLDEN_KWARGS
    header = struct.pack("<BBBBBBBHB", 0xFD, 32, 0, 0, 42, 255, 190, 45001 & 0xFFFF, 45001 >> 16)
    payload = struct.pack("<Q3ffff", g["time_usec"], *g["s_ff"], g["psi"], g["psi_dot"], g["psi_ddot"])
    crc = _x25(header[1:] + payload + bytes([crc_extra]))
    assert header + payload + struct.pack("<H", crc) == GOLDEN_FL_SNAP_FF


# --- Dialect hash -------------------------------------------------------------


def test_dialect_hash_is_xml_hash_and_changes_with_xml(tmp_path: Path) -> None:
    data = md.XML_PATH.read_bytes()
    assert md.DIALECT_HASH == md.xml_hash(data) == int.from_bytes(hashlib.sha256(data).digest()[:8], "big")
    copy = tmp_path / "quadfl.xml"
    copy.write_bytes(data.replace(b"Sender role.", b"Sender role (changed)."))
    assert md.xml_hash(copy.read_bytes()) != md.DIALECT_HASH
    copy.write_bytes(data)
    assert md.xml_hash(copy.read_bytes()) == md.DIALECT_HASH
    assert 0 <= md.DIALECT_HASH < 2**64


def test_dialect_hash_survives_fl_hello() -> None:
    mod = md.dialect()
    mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    pkt = mod.MAVLink_fl_hello_message(md.DIALECT_HASH, 2**64 - 1, 1, mod.FL_ROLE_VEHICLE).pack(mav)
    (msg,) = md.new_mavlink(0, 0).parse_buffer(pkt)
    assert msg.dialect_hash == md.DIALECT_HASH and msg.config_hash == 2**64 - 1


# --- Generation and cache -----------------------------------------------------


def test_generation_is_cached(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    before = md._GENERATED
    py = md.ensure_generated()
    assert md._GENERATED == before + 1
    assert py.is_relative_to(tmp_path / "quadfl" / "dialect")
    assert py.name == "quadfl.py" and len(py.parent.name) == 16
    pyc = Path(importlib.util.cache_from_source(str(py)))
    assert pyc.is_file()
    stamps = (py.stat().st_mtime_ns, pyc.stat().st_mtime_ns)
    assert md.ensure_generated() == py
    assert md._GENERATED == before + 1
    assert (py.stat().st_mtime_ns, pyc.stat().st_mtime_ns) == stamps
    leftovers = [p for p in py.parent.parent.iterdir() if p.name.startswith(".")]
    assert not leftovers, "temporary folder left behind"
    # A fresh process finds it in the cache and does not regenerate.
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path), PYTHONPATH=str(REPO))
    code = "import mavlink_dialect as d; m = d.dialect(); print(d._GENERATED, m.DIALECT, m.__file__)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0", "quadfl", str(py)]


def test_unwritable_cache_falls_back_to_tempdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    root = md.cache_root()
    assert root.is_relative_to(tmp_path / "tmp") and root.is_dir()


@pytest.mark.parametrize(
    "body",
    [
        '<message id="45010" name="BAD"><description>x</description>'
        '<field type="float13" name="a">x</field></message>',
        '<message id="45010" name="BAD"><description>x</description><field type="float" name="a">x</field>',
    ],
    ids=["bad-type", "not-well-formed"],
)
def test_bad_xml_raises_dialect_error(tmp_path: Path, body: str) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text(
        f'<?xml version="1.0"?><mavlink><include>common.xml</include><messages>{body}</messages></mavlink>'
    )
    with pytest.raises(md.DialectError, match="bad.xml"):
        md.ensure_generated(bad, root=tmp_path / "cache")
