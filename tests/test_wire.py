"""mavlink_dialect.wire: per-datagram framing, reject counting, signing."""
import struct

import pytest

import mavlink_dialect as md
from mavlink_dialect.wire import Receiver, Rejects, enable_signing, strip_signature

KEY = bytes(range(32))
WRONG = bytes(32)


def _snap(mav, t=1000):
    m = md.dialect().MAVLink_fl_snap_ff_message(t, [1.0, 2.0, 3.0], 0.1, 0.0, 0.0)
    return md.pack(m, mav)


def _ground(key=None, ts=10**12):
    mav = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    if key is not None:
        enable_signing(mav, key, ts)
    return mav


def test_signing_accepts_right_key_refuses_the_rest():
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID, key=KEY, require_signed=True)
    good = _snap(_ground(KEY))
    assert len(rx.decode_datagram(good)) == 1
    assert rx.decode_datagram(good) == [] and rx.rejects.replayed == 1          # the same packet again
    assert rx.decode_datagram(_snap(_ground())) == [] and rx.rejects.unsigned == 1
    assert rx.decode_datagram(_snap(_ground(WRONG))) == [] and rx.rejects.bad_signature == 1


def test_forged_future_timestamp_does_not_lock_the_ground_out():
    """A packet signed with the wrong key and a far-future timestamp must not
    move the stream's timestamp: the genuine ground's next packet still passes."""
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID, key=KEY, require_signed=True)
    real = _ground(KEY, ts=10**12)
    assert len(rx.decode_datagram(_snap(real, 1))) == 1
    forged = _snap(_ground(WRONG, ts=2**47), 2)
    assert rx.decode_datagram(forged) == [] and rx.rejects.bad_signature == 1
    assert len(rx.decode_datagram(_snap(real, 3))) == 1


def _with_timestamp(pkt: bytes, ts: int) -> bytes:
    """A signed packet with its signing timestamp rewritten (signature left as it was)."""
    b = bytearray(pkt)
    b[-12:-6] = struct.pack("<IH", ts & 0xFFFFFFFF, ts >> 32)
    return bytes(b)


def test_the_signature_covers_the_timestamp_and_is_checked_first():
    """A genuine packet with its timestamp pushed far ahead no longer verifies:
    refused as a bad signature, and the stream has not moved (the genuine
    sender carries on). A far-future packet signed with the right key is
    believed, so the order of the checks is what protects the stream: after
    it, the genuine sender's older timestamps are replays."""
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID, key=KEY, require_signed=True)
    real = _ground(KEY, ts=10**12)
    assert len(rx.decode_datagram(_snap(real, 1))) == 1
    assert rx.decode_datagram(_with_timestamp(_snap(real, 2), 2**47)) == []
    assert rx.rejects.as_dict() == {**Rejects().as_dict(), "bad_signature": 1}
    assert [m.time_usec for m in rx.decode_datagram(_snap(real, 3))] == [3]
    assert len(rx.decode_datagram(_snap(_ground(KEY, ts=2**47), 4))) == 1
    assert rx.decode_datagram(_snap(real, 5)) == [] and rx.rejects.replayed == 1
    assert rx.accepted == 3 and rx.rejects.total() == 2


def test_each_signing_stream_keeps_its_own_timestamp():
    """Streams are (link id, system, component): a second link of the same
    ground starts far behind the first and is not a replay; a replay within
    either stream still is."""
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID, key=KEY, require_signed=True)
    link0 = _ground(KEY, ts=2**40)
    link1 = md.new_mavlink(md.GROUND_SYSID, md.GROUND_COMPID)
    enable_signing(link1, KEY, 10**9, link_id=1)
    first0 = _snap(link0, 1)
    assert len(rx.decode_datagram(first0)) == 1
    first1 = _snap(link1, 2)
    assert len(rx.decode_datagram(first1)) == 1
    assert rx.decode_datagram(first1) == [] and rx.decode_datagram(first0) == []
    assert rx.rejects.as_dict() == {**Rejects().as_dict(), "replayed": 2}
    assert len(rx.decode_datagram(_snap(link0, 3) + _snap(link1, 4))) == 2


def test_receiver_refuses_a_codec_with_a_key_and_signing_without_one():
    """The Receiver verifies signatures itself; a codec with a signing key
    would run pymavlink's own check inside ``decode`` (the one that moves the
    timestamp first), so it is refused when the Receiver is made."""
    codec = md.new_mavlink(1, 1)
    enable_signing(codec, KEY, 10**12)
    with pytest.raises(ValueError, match="codec"):
        Receiver(codec, md.GROUND_SYSID, key=KEY, require_signed=True)
    with pytest.raises(ValueError, match="needs a key"):
        Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID, require_signed=True)


def test_framing_and_kinds():
    rx = Receiver(md.new_mavlink(1, 1), md.GROUND_SYSID)
    pkt = _snap(_ground())
    assert len(rx.decode_datagram(pkt + pkt)) == 2                # two packets in one datagram
    assert rx.decode_datagram(pkt[:-3]) == [] and rx.rejects.truncated == 1
    bad = bytearray(pkt)
    bad[12] ^= 0xFF
    assert rx.decode_datagram(bytes(bad)) == [] and rx.rejects.crc == 1
    assert rx.decode_datagram(b"hello") == [] and rx.rejects.garbage == 1
    m1 = md.dialect().MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(_ground(), force_mavlink1=True)
    assert rx.decode_datagram(m1) == [] and rx.rejects.mavlink1 == 1
    assert rx.decode_datagram(_snap(md.new_mavlink(42, 1))) == [] and rx.rejects.foreign == 1
    assert rx.decode_datagram(b"\xfd" * 5000) == [] and rx.rejects.oversized == 1


def test_strip_signature_gives_a_valid_unsigned_packet():
    signed = _snap(_ground(KEY))
    m = md.new_mavlink(1, 1).decode(bytearray(signed))
    plain = strip_signature(signed, m.crc_extra)
    assert len(plain) == len(signed) - 13 and not plain[2] & 1
    assert md.new_mavlink(1, 1).decode(bytearray(plain)).s_ff == m.s_ff


def test_frames_due_together_share_a_datagram_and_decode_as_they_would_apart():
    """join_frames: whole frames joined in order decode to the same messages,
    and the same reject counts, as one per datagram; a frame whose header the
    link corrupted, or a batch past MAX_DATAGRAM, stays one per datagram."""
    import mavlink_dialect as md
    from mavlink_dialect.wire import MAX_DATAGRAM, Receiver, join_frames, whole_frame
    mod = md.dialect()
    mav = md.new_mavlink(md.VEHICLE_SYSID, md.VEHICLE_COMPID)
    a = md.pack(mod.MAVLink_fl_vehicle_state_message(1000, 9.8, 0.1, 9.7, 4), mav)
    b = md.pack(mod.MAVLink_heartbeat_message(2, 12, 0, 4, 4, 3), mav)
    assert whole_frame(a) and whole_frame(b)
    joined = join_frames([a, b])
    assert joined == [a + b]

    def decoded(datagrams):
        rx = Receiver(md.new_mavlink(200, 26), md.VEHICLE_SYSID)
        msgs = [m for d in datagrams for m in rx.decode_datagram(d)]
        return [(m.get_type(), m.get_msgbuf()) for m in msgs], rx.rejects.as_dict()
    assert decoded(joined) == decoded([a, b])
    bad_crc = a[:-1] + bytes([a[-1] ^ 0xFF])            # payload intact, CRC wrong: still whole
    assert join_frames([bad_crc, b]) == [bad_crc + b]
    assert decoded(join_frames([bad_crc, b])) == decoded([bad_crc, b])
    bad_len = a[:1] + bytes([a[1] ^ 0x04]) + a[2:]     # header corrupted: alone
    assert not whole_frame(bad_len) and join_frames([bad_len, b]) == [bad_len, b]
    bad_magic = b"\x00" + a[1:]
    assert join_frames([b, bad_magic]) == [b, bad_magic]
    many = [a] * (MAX_DATAGRAM // len(a) + 1)
    assert join_frames(many) == many
    assert join_frames([a]) == [a] and join_frames([]) == []
