"""The parameter protocol over the configuration (offboard/params.py)."""
import math
import struct

import pytest
from pymavlink.dialects.v20 import common

from configs.schema import load_config, shared_hash
from offboard.params import INT32, REAL32, ParamTable, decode_value, encode_value


@pytest.fixture
def table():
    return ParamTable(load_config("hover"))


def test_names_fit_and_cover_the_tunable_keys_and_px4s(table):
    names = table.names()
    assert all(len(n) <= 16 for n in names) and len(set(names)) == len(names)
    for n in ("MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MPC_XY_CRUISE", "MPC_ACC_HOR", "FL_L1_OMEGA_C", "FL_COMP",
              "FL_K1_X", "FL_K1_Y", "FL_K1_Z", "FL_TAU_U", "CAL_GYRO0_ID"):
        assert n in names


def test_list_read_and_encoding(table):
    msgs = table.on_request_list()
    assert len(msgs) == len(table.specs) and [m["param_index"] for m in msgs] == list(range(len(msgs)))
    (m,) = table.on_request_read(b"MIS_TAKEOFF_ALT\0", -1)
    assert m["param_value"] == 1.5 and m["param_type"] == REAL32
    (m,) = table.on_request_read("", 0)
    assert m["param_id"] == b"MIS_TAKEOFF_ALT"
    assert table.on_request_read(b"NOPE", -1) == [] and table.unknown == 1
    assert math.isnan(table.on_request_read(b"FL_TAU_U")[0]["param_value"])      # null
    comp = table.on_request_read(b"FL_COMP")[0]
    assert comp["param_type"] == INT32 and struct.pack("<f", comp["param_value"]) == struct.pack("<i", 0)
    assert decode_value(encode_value(2, INT32), INT32) == 2.0
    mav = common.MAVLink(None, srcSystem=1, srcComponent=1)
    back = common.MAVLink(None).parse_char(mav.param_value_encode(**msgs[0].fields).pack(mav))
    assert back.param_id == "MIS_TAKEOFF_ALT" and back.param_value == 1.5


def test_a_valid_set_changes_only_that_key(table):
    old = table.cfg
    msgs, new = table.on_set(b"MIS_TAKEOFF_ALT", 2.0, REAL32)
    assert new.gcs.takeoff_alt_m == 2.0 and msgs[0]["param_value"] == 2.0 and len(msgs) == 1
    assert new.gcs.max_speed_m_s == old.gcs.max_speed_m_s and new.control == old.control
    assert shared_hash(new) == shared_hash(old)
    _, new = table.on_set(b"FL_COMP", encode_value(2, INT32), INT32)
    assert new.compensation == "l1" and new.strategy is None
    _, new = table.on_set(b"FL_L1_OMEGA_C", 5.0, REAL32)
    assert new.l1.omega_c == 5.0 and new.compensation == "l1"      # the table keeps the latest config


@pytest.mark.parametrize("name, value, ptype, words", [
    (b"MIS_TAKEOFF_ALT", 500.0, REAL32, ["out of range"]),
    (b"FL_PL_U_MAX", 46.0, REAL32, ["above its guard"]),             # a cross-check, as on load
    (b"COM_OF_LOSS_T", float("nan"), REAL32, ["not a number"]),
    (b"FL_COMP", encode_value(7, INT32), INT32, ["not one of"]),
    (b"FL_K1_X", 5.0, REAL32, ["read-only", "handshake"]),
    (b"FL_CONTROLLER", encode_value(1, INT32), INT32, ["read-only"]),
])
def test_a_refused_set_answers_the_unchanged_value_and_a_reason(table, name, value, ptype, words):
    before = table.on_request_read(name)[0]["param_value"]
    msgs, new = table.on_set(name, value, ptype)
    assert new is None and table.refused == 1
    assert msgs[0].name == "PARAM_VALUE" and msgs[0]["param_value"] == before
    text = b"".join(m["text"] for m in msgs[1:]).decode()
    for w in words:
        assert w in text


def test_unknown_set_is_counted_and_reported(table):
    msgs, new = table.on_set(b"SYS_AUTOSTART", 1.0, REAL32)
    assert new is None and table.unknown == 1 and msgs[0].name == "STATUSTEXT"


def test_every_hashed_key_is_listed_read_only(table):
    from dataclasses import fields

    from configs.schema import Control
    ro = {s.path for s in table.specs if s.read_only}
    assert {("control", f.name) for f in fields(Control)} | {("controller",)} <= ro
    assert not any(s.path[:1] == ("control",) and not s.read_only for s in table.specs)
