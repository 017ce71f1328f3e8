"""mavlink_dialect.fastpath: every byte it packs and every value it decodes is
pymavlink's own, over random field values (NaN, Inf, float32 extremes,
subnormals, -0.0, trailing zeros), sequence numbers wrapping per component,
and MAVLink 2 signing; the Receiver counts every reject as it does with
pymavlink's decoder; a layout the dialect does not have falls back to
pymavlink."""
from __future__ import annotations

import math
import random
import struct

import pytest

import mavlink_dialect as md
from mavlink_dialect import fastpath
from mavlink_dialect.crc import crc16, crc16_py
from mavlink_dialect.fastpath import Packer
from mavlink_dialect.wire import Receiver, enable_signing, strip_signature, validate

KEY = bytes(range(32))
WRONG = bytes(32)
F32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
F32_TINY = struct.unpack("<f", b"\x01\x00\x00\x00")[0]          # the smallest subnormal
SPECIAL = (0.0, -0.0, 1.0, -1.0, F32_MAX, -F32_MAX, F32_TINY, -F32_TINY, 1.1754943508222875e-38,
           1e-50, -1e-50,                                      # round to (-)0 in float32
           math.nan, -math.nan, math.inf, -math.inf, 1e6, 1e6 + 1, -1e8, 3.0e38)
INT_RANGE = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
             "uint32_t": (0, 2**32 - 1), "uint64_t": (0, 2**64 - 1)}
N = 400                     # random messages per case


def _cls(name):
    return getattr(md.dialect(), f"MAVLink_{name.lower()}_message")


def _float(rng: random.Random, zero_p: float, special=SPECIAL) -> float:
    r = rng.random()
    if r < zero_p:
        return 0.0
    if r < zero_p + 0.15:
        return rng.choice(special)
    if r < zero_p + 0.35:
        return rng.choice((-1, 1)) * 10.0 ** rng.uniform(-45, 38.5)
    return rng.uniform(-20.0, 20.0)


def _int(rng: random.Random, ftype: str) -> int:
    lo, hi = INT_RANGE[ftype]
    return rng.choice((lo, hi, 0, 1, rng.randint(lo, hi), rng.randint(lo, hi)))


def random_args(rng: random.Random, name: str, special=SPECIAL) -> list:
    """Constructor arguments of message ``name``: random values of each field's
    type, arrays as lists; sometimes every field after a random one zero (the
    payload's trailing zeros, which MAVLink 2 cuts), sometimes all zero."""
    cls = _cls(name)
    alen = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    zero_from = rng.choice((None, None, None, 0, rng.randrange(len(cls.ordered_fieldnames))))
    zeroed = set(cls.ordered_fieldnames[zero_from:]) if zero_from is not None else set()
    zero_p = rng.choice((0.0, 0.1, 0.5))
    def one(fname, ftype):
        if fname in zeroed:
            return 0 if ftype != "float" else 0.0
        return _float(rng, zero_p, special) if ftype == "float" else _int(rng, ftype)

    args = []
    for fname, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = alen[fname]
        args.append([one(fname, ftype) for _ in range(n)] if n else one(fname, ftype))
    return args


def _codecs(sysid: int, compids, key=None, ts=0, seq0=None, rng=None):
    out = []
    for k, comp in enumerate(compids):
        mav = md.new_mavlink(sysid, comp)
        mav.seq = seq0 if seq0 is not None else rng.randrange(256)
        if key is not None:
            enable_signing(mav, key, ts + 1000 * k, link_id=k)
        out.append(mav)
    return out


# ------------------------------------------------------------------ packing --
def test_every_hot_message_is_fast_pathed_with_this_dialect():
    assert fastpath.fallbacks() == []
    rx = Receiver(md.new_mavlink(1, 1), None)
    assert set(rx._decoders) == {c.id for c in fastpath.DECODED}


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
@pytest.mark.parametrize("name", list(fastpath.HOT))
def test_pack_is_pymavlink_byte_for_byte(name, signed):
    """Three components of one system, each with its own sequence number
    (started near 255, so each wraps), packing in random order; now and then a
    HEARTBEAT through pymavlink on the same codec. The fast packer and
    pymavlink, on twin codecs, give the same bytes and leave the codecs'
    sequence numbers and signing timestamps the same."""
    rng = random.Random(f"{name}-{signed}")
    key = KEY if signed else None
    ts = 10**12 if signed else 0
    fast = _codecs(md.GROUND_SYSID, (26, 25, 190), key, ts, seq0=250)
    ref = _codecs(md.GROUND_SYSID, (26, 25, 190), key, ts, seq0=250)
    packers = [getattr(Packer(m), name.lower()) for m in fast]
    cls = _cls(name)
    hb = md.dialect().MAVLink_heartbeat_message
    wrapped = [0, 0, 0]
    for _ in range(N):
        k = rng.randrange(3)
        before = fast[k].seq
        if rng.random() < 0.05:
            assert md.pack(hb(6, 8, 0, 0, 4, 3), fast[k]) == md.pack(hb(6, 8, 0, 0, 4, 3), ref[k])
        args = random_args(rng, name)
        got = packers[k](*args)
        want = md.pack(cls(*args), ref[k])
        assert got == want, (name, args)
        wrapped[k] += fast[k].seq < before
        assert [m.seq for m in fast] == [m.seq for m in ref]
        assert [m.signing.timestamp for m in fast] == [m.signing.timestamp for m in ref]
    assert all(wrapped), "every component's sequence number wrapped at 255"
    if signed:
        assert got[2] & 1 and len(got) == got[1] + 12 + 13


def test_pack_takes_tuples_and_numpy_arrays_as_pymavlink_does():
    np = pytest.importorskip("numpy")
    a, b = md.new_mavlink(1, 25), md.new_mavlink(1, 25)
    p = np.array([0.1, -2.0, 3.5])
    q = (0.9, 0.1, -0.2, 0.3)
    got = Packer(a).sim_truth(np.uint64(42), p, p * 2, q, p.tolist(), np.float64(9.81))
    assert got == md.pack(_cls("SIM_TRUTH")(42, list(p), list(p * 2), list(q), p.tolist(), 9.81), b)


@pytest.mark.parametrize("signed", [False, True])
def test_sim_truth_of_a_plant_state_is_sim_truth_of_its_slices(signed):
    """The 500 Hz loop packs SIM_TRUTH from the plant's state tuple (rotor plant: 17
    values, the rotor speeds past the 13 it reads): the same bytes, sequence and signing."""
    import random
    rnd = random.Random(5)
    a, b = (_codecs(1, (1,), KEY if signed else None, 10**12, seq0=250)[0] for _ in range(2))
    for k in range(12):
        x = tuple(rnd.uniform(-50, 50) for _ in range(17))
        u = rnd.uniform(0, 20)
        got = Packer(a).sim_truth_state(2000 * k, x, u)
        assert got == Packer(b).sim_truth(2000 * k, x[0:3], x[3:6], x[6:10], x[10:13], u)
    assert a.seq == b.seq and a.signing.timestamp == b.signing.timestamp


@pytest.mark.parametrize("bad", [("u", 1e39), ("mode", 256), ("mode", -1), ("time_usec", -1), ("time_usec", 2**64)])
def test_unpackable_values_raise_as_pymavlink_and_change_nothing(bad):
    field, value = bad
    fast, ref = (_codecs(1, (1,), KEY, 10**12, seq0=7)[0] for _ in range(2))
    args = {"time_usec": 1, "u": 9.8, "u_dot": 0.0, "u_des": 9.8, "mode": 1}
    args[field] = value
    with pytest.raises((struct.error, OverflowError)) as want:
        md.pack(_cls("FL_VEHICLE_STATE")(**args), ref)
    with pytest.raises(want.type):
        Packer(fast).fl_vehicle_state(**args)
    assert fast.seq == ref.seq == 7 and fast.signing.timestamp == ref.signing.timestamp == 10**12


def test_golden_bytes_fl_snap_ff_through_the_fast_path():
    from test_dialect import GOLDEN_FL_SNAP_FF, GOLDEN_KWARGS

    mav = md.new_mavlink(255, 190)
    mav.seq = 42
    assert Packer(mav).fl_snap_ff(**GOLDEN_KWARGS) == GOLDEN_FL_SNAP_FF
    assert mav.seq == 43


def test_odometry_with_other_covariance_lengths_is_pymavlink_s():
    cov = [0.5] * 22                               # pymavlink reads the first 21
    a, b = md.new_mavlink(1, 1), md.new_mavlink(1, 1)
    args = [7, 1, 1, 1.0, 2.0, 3.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, cov, cov, 0, 6, 100]
    assert Packer(a).odometry(*args) == md.pack(_cls("ODOMETRY")(*args), b)


# ----------------------------------------------------------------- decoding --
def _same_value(x, y) -> bool:
    if isinstance(x, float) or isinstance(y, float):
        return struct.pack("<d", x) == struct.pack("<d", y)      # NaN == NaN, -0.0 != 0.0
    if isinstance(x, list):
        return len(x) == len(y) and all(_same_value(a, b) for a, b in zip(x, y))
    return type(x) is type(y) and x == y


def assert_same_message(f, p):
    """A light message and pymavlink's message of the same frame agree."""
    assert type(f) in fastpath.DECODED
    assert f.get_type() == p.get_type() and f.get_msgId() == p.get_msgId() and f.crc_extra == p.crc_extra
    assert (f.get_srcSystem(), f.get_srcComponent(), f.get_seq()) == (p.get_srcSystem(), p.get_srcComponent(),
                                                                      p.get_seq())
    assert bytes(f.get_msgbuf()) == bytes(p.get_msgbuf()) and f.get_signed() == p.get_signed()
    for fname in p.get_fieldnames():
        assert _same_value(getattr(f, fname), getattr(p, fname)), fname
    assert validate(f) == validate(p)


def _reframe(frame: bytes, payload: bytes, crc_extra: int) -> bytes:
    """``frame``'s header with another payload (at most 255 bytes; length and CRC made right)."""
    payload = payload[:255]
    body = bytes((len(payload),)) + frame[2:10] + payload
    body = bytes((body[0], body[1] & ~1 & 0xFF)) + body[2:]        # unsigned
    return b"\xfd" + body + struct.pack("<H", crc16(bytes((crc_extra,)), crc16(body)))


def _variants(rng: random.Random, frame: bytes, crc_extra: int):
    """The frame, and what a hostile or broken sender makes of it."""
    yield frame
    payload = frame[10:10 + frame[1]]
    yield _reframe(frame, payload[:rng.randrange(0, len(payload) + 1)], crc_extra)      # shorter, even empty
    yield _reframe(frame, payload + bytes(rng.randrange(1, 40)), crc_extra)             # zeros beyond its length
    yield _reframe(frame, payload + rng.randbytes(rng.randrange(1, 40)), crc_extra)     # junk beyond its length
    yield _reframe(frame, rng.randbytes(rng.randrange(0, 256)), crc_extra)              # any length at all
    bad = bytearray(frame)
    bad[rng.randrange(1, len(bad))] ^= 1 << rng.randrange(8)                            # a bit flipped
    yield bytes(bad)
    yield frame[:10] + frame[10:-2] + bytes(((frame[-2] + 1) & 0xFF, frame[-1]))        # CRC off by one


def _both(peer=None, key=None) -> tuple[Receiver, Receiver]:
    """A Receiver with the fast decoder and one with pymavlink's, alike otherwise."""
    return tuple(Receiver(md.new_mavlink(1, 1), peer, key=key, require_signed=key is not None, fast=fast)
                 for fast in (True, False))


def assert_receivers_agree(fast: Receiver, slow: Receiver, datagram: bytes):
    got, want = fast.decode_datagram(datagram), slow.decode_datagram(datagram)
    assert fast.rejects == slow.rejects and fast.accepted == slow.accepted
    assert fast._streams == slow._streams
    assert len(got) == len(want)
    for f, p in zip(got, want):
        if type(f) in fastpath.DECODED:
            assert_same_message(f, p)
        else:
            assert f == p
    return got


@pytest.mark.parametrize("cls", fastpath.DECODED, ids=lambda c: c.msgname)
def test_decode_is_pymavlink_decode(cls):
    """Packets of random values, and shorter, longer, corrupted copies, through
    a Receiver with the fast decoder and one with pymavlink's: the same
    messages (every field, bit for bit, NaN included), the same value verdicts
    (``validate``), the same rejects."""
    rng = random.Random(cls.msgname)
    fast, slow = _both()
    mav = md.new_mavlink(200, 26)
    n_fast = 0
    for _ in range(N):
        frame = md.pack(_cls(cls.msgname)(*random_args(rng, cls.msgname)), mav)
        for d in _variants(rng, frame, cls.crc_extra):
            n_fast += sum(type(m) is cls for m in assert_receivers_agree(fast, slow, d))
    assert n_fast > 3 * N and fast.rejects.crc > N


@pytest.mark.parametrize("cls", fastpath.DECODED, ids=lambda c: c.msgname)
def test_decode_with_peer_and_signing_counts_as_pymavlink(cls):
    """Signed by the key, by another key, unsigned, replayed, from a foreign
    system, several per datagram: every count the same either way."""
    rng = random.Random("signed-" + cls.msgname)
    fast, slow = _both(peer=md.GROUND_SYSID, key=KEY)
    good = _codecs(md.GROUND_SYSID, (26, 25), KEY, 10**12, rng=rng)
    wrong = _codecs(md.GROUND_SYSID, (26,), WRONG, 10**13, rng=rng)
    plain = _codecs(md.GROUND_SYSID, (26,), rng=rng)
    foreign = _codecs(42, (26,), KEY, 10**12, rng=rng)
    sent = []
    for _ in range(N):
        mav = rng.choice(good + good + wrong + plain + foreign)
        frame = md.pack(_cls(cls.msgname)(*random_args(rng, cls.msgname)), mav)
        sent.append(frame)
        d = frame if rng.random() < 0.7 else b"".join(rng.choice(sent) for _ in range(rng.randrange(1, 4)))
        assert_receivers_agree(fast, slow, d)
    r = fast.rejects
    assert fast.accepted and r.bad_signature and r.unsigned and r.replayed and r.foreign
    assert fast.mav.signing.sig_count == slow.mav.signing.sig_count


def test_light_messages_offer_what_pymavlink_s_do():
    """Anything beyond the fields and the accessors comes from pymavlink's own
    decode of the frame: ``pack`` (the ground-station face forwards ODOMETRY),
    ``to_dict``, ``str``, equality."""
    rng = random.Random(3)
    finite = [x for x in SPECIAL if math.isfinite(x)]             # pymavlink's == is False for NaN
    for cls in fastpath.DECODED:
        frame = md.pack(_cls(cls.msgname)(*random_args(rng, cls.msgname, finite)), md.new_mavlink(1, 1))
        (f,), (p,) = (rx.decode_datagram(frame) for rx in _both())
        assert type(f) is cls and f.to_pymavlink() == p and f == p and str(f) == str(p)
        assert f.get_header().srcSystem == 1 and f.get_crc() == p.get_crc()
        assert _same_value(list(f.to_dict().values()), list(p.to_dict().values()))
        a, b = md.new_mavlink(7, 7), md.new_mavlink(7, 7)
        assert md.pack(f, a) == md.pack(p, b) and a.seq == b.seq == 1
        with pytest.raises(AttributeError):
            f.no_such_field  # noqa: B018


def test_a_layout_the_dialect_does_not_have_falls_back_to_pymavlink(monkeypatch):
    lay = fastpath.HOT["FL_SNAP_FF"]
    monkeypatch.setitem(fastpath.HOT, "FL_SNAP_FF", lay._replace(fmt="<Q3fff"))     # psi_ddot "forgotten"
    monkeypatch.setattr(fastpath, "_checked", None)
    assert fastpath.fallbacks() == ["FL_SNAP_FF"]
    assert lay.msgid not in fastpath.decoders()
    a, b = md.new_mavlink(200, 26), md.new_mavlink(200, 26)
    enable_signing(a, KEY, 5)
    enable_signing(b, KEY, 5)
    args = (1, [1.0, 2.0, 3.0], 0.1, 0.2, 0.3)
    assert Packer(a).fl_snap_ff(*args) == md.pack(_cls("FL_SNAP_FF")(*args), b)
    (m,) = Receiver(md.new_mavlink(1, 1), None).decode_datagram(md.pack(_cls("FL_SNAP_FF")(*args), b))
    assert type(m) is _cls("FL_SNAP_FF")
    monkeypatch.setattr(fastpath, "_checked", None)


def test_strip_signature_is_the_unsigned_packet():
    rng = random.Random(5)
    signed, plain = _codecs(200, (26,), KEY, 10**12, seq0=9)[0], _codecs(200, (26,), seq0=9)[0]
    for name in fastpath.HOT:
        args = random_args(rng, name)
        s = getattr(Packer(signed), name.lower())(*args)
        assert strip_signature(s, _cls(name).crc_extra) == getattr(Packer(plain), name.lower())(*args)


def test_crc_without_fastcrc_is_the_same():
    rng = random.Random(9)
    for _ in range(50):
        data = rng.randbytes(rng.randrange(0, 300))
        init = rng.randrange(65536)
        assert crc16_py(data, init) == crc16(data, init) == crc16(bytearray(data), init)
    assert crc16_py(b"123456789") == crc16(b"123456789") == 0x6F91      # CRC-16/MCRF4XX's check value


def test_light_log_reader_is_pymavlink_s(tmp_path):
    """A log of every hot message (random values, NaN, cut trailing zeros;
    signed; shorter, longer, corrupted payloads) among others (HEARTBEAT,
    MAVLink 1), with garbage between records and a cut tail:
    ``read_tlog(light=True)``, which the reports read with, yields the same
    records as pymavlink's decode, every field bit for bit, and the same stats."""
    from mavlink_dialect.tlog import read_tlog

    rng = random.Random("tlog")
    plain, signer = md.new_mavlink(1, 1), md.new_mavlink(1, 25)
    enable_signing(signer, KEY, 5)
    mod = md.dialect()
    hb = mod.MAVLink_heartbeat_message(mod.MAV_TYPE_QUADROTOR, mod.MAV_AUTOPILOT_GENERIC, 0, 0, 0, 3)
    blob, t = bytearray(), 0
    for _ in range(N):
        name = rng.choice(list(fastpath.HOT))
        msg = _cls(name)(*random_args(rng, name))
        frames = [md.pack(msg, rng.choice((plain, plain, signer)))]
        if rng.random() < 0.3:
            frames = list(_variants(rng, frames[0], msg.crc_extra))
        if rng.random() < 0.1:
            frames.append(hb.pack(plain))
        if name == "POSITION_TARGET_LOCAL_NED" and rng.random() < 0.3:
            frames.append(msg.pack(plain, force_mavlink1=True))
        for d in frames:
            t += 4
            blob += t.to_bytes(8, "big") + d
        if rng.random() < 0.05:
            blob += rng.randbytes(rng.randrange(1, 30)) + b"\xfd"
    path = tmp_path / "hot.tlog"
    path.write_bytes(bytes(blob[:-7]))
    light, slow = read_tlog(path, light=True), read_tlog(path)
    got, want = list(light), list(slow)
    assert light.stats == slow.stats and len(got) == len(want)
    assert light.stats.bad_data and light.stats.mavlink1 and light.stats.truncated_bytes
    n_light = 0
    for (t1, f), (t2, p) in zip(got, want):
        assert t1 == t2 and f.get_type() == p.get_type() and bytes(f.get_msgbuf()) == bytes(p.get_msgbuf())
        assert (f.get_srcSystem(), f.get_srcComponent(), f.get_seq()) == (p.get_srcSystem(), p.get_srcComponent(),
                                                                          p.get_seq())
        n_light += type(f) in fastpath.LOGGED
        for fname in p.get_fieldnames():
            assert _same_value(getattr(f, fname), getattr(p, fname)), fname
    assert {type(f) for _, f in got} >= set(fastpath.LOGGED) and n_light > N
