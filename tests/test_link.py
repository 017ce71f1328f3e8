"""The emulated radio link model (vehicle_sil/link.py).

Statistical tests use fixed seeds, so they are deterministic; their tolerances
are derived from the standard error of the estimate (a few sigma), so a
correct model passes for essentially any seed and a wrong one fails.
"""
import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from configs.schema import load_config
from vehicle_sil.link import (
    DRAWS_PER_PACKET, PRESETS, DelayLine, Delivery, LinkDirection, LinkParams, apply_corruption,
    load_trace, make_links, make_links_from_params)
from vehicle_sil.link_config import link_params

# What a preset does not set, as a scenario might: a fixed latency, jitter, bursty
# loss, duplicates, a little corruption (so that every draw of the model is exercised).
LOSSY = {"radio-2g4": dict(latency_ms=2.0, jitter_ms=0.5, jitter_dist="exponential", loss=0.01,
                           burst_len=3.0, duplicate=0.001),
         "telemetry-57k6": dict(latency_ms=20.0, jitter_ms=20.0, jitter_dist="uniform", loss=0.02,
                                burst_len=4.0, duplicate=0.0005, corrupt=0.0001)}


def radio(name: str) -> LinkParams:
    """A preset's three fields (rate, overhead, queue limit) with LOSSY's others."""
    return LinkParams(**dataclasses.asdict(PRESETS[name]), **LOSSY[name])


def rng(seed=0):
    return np.random.default_rng(seed)


def delays(link, n, spacing_us=100_000, nbytes=40, t0=0):
    """Send n packets ``spacing_us`` apart; (send times, arrival lists)."""
    ts = [t0 + i * spacing_us for i in range(n)]
    return ts, [link.transmit(t, nbytes) for t in ts]


def loss_runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True values."""
    x = np.concatenate(([0], lost.astype(np.int8), [0]))
    d = np.diff(x)
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


# ------------------------------------------------------------- fixed latency

def test_fixed_latency_is_exact_and_min_latency_is_it():
    link = LinkDirection(10_000)
    for t in (0, 1, 999, 123_456_789):
        assert link.transmit(t, 30) == [t + 10_000]
    assert link.min_latency_us == 10_000 and link.latency_us == 10_000
    assert link.sent == 4 and link.bytes == link.bytes_sent == 120
    s = link.stats()
    assert s["delivered"] == 4 and s["duplicated"] == s["corrupted"] == 0
    assert sum(v for k, v in s.items() if k.startswith("lost_")) == 0


def test_make_links_from_the_current_config():
    real = dataclasses.replace(load_config().link, uplink_latency_ms=10.0, downlink_latency_ms=2.5)
    for cfg in (real, SimpleNamespace(uplink_latency_ms=10.0, downlink_latency_ms=2.5)):
        up, down = make_links(cfg)
        assert (up.min_latency_us, down.min_latency_us) == (10_000, 2_500)
        assert up.latency_us == 10_000
        assert up.transmit(1000, 50) == [11_000] and down.transmit(1000, 50) == [3_500]
        # a back-dated send (lockstep answers) still arrives exactly latency later
        assert up.transmit(400, 50) == [10_400]
        # lossless, zero jitter, unlimited: every packet exactly on time
        ts, arr = delays(down, 2000, spacing_us=7, nbytes=300, t0=5000)
        assert arr == [[t + 2_500] for t in ts]


def test_arrivals_never_before_min_latency(tmp_path):
    trace = tmp_path / "t.csv"
    trace.write_text("seq,t_send_us,t_arrive_us\n0,0,3000\n1,100,\n2,200,9000\n3,300,3301\n")
    configs = [
        LinkParams(latency_ms=5, jitter_ms=3, jitter_dist=d, in_order=o, loss=0.1, duplicate=0.2)
        for d in ("uniform", "exponential", "normal") for o in (True, False)
    ] + [
        LinkParams(latency_ms=1.5, rate_bytes_s=7200, overhead_bytes=10, duplicate=0.3,
                   queue_limit_bytes=2000, blackouts=((0.1, 0.05),)),
        LinkParams(latency_ms=0.25, trace=trace, in_order=False, rate_bytes_s=50_000, overhead_bytes=7),
        *(radio(name) for name in PRESETS),
    ]
    g = rng(11)
    for i, p in enumerate(configs):
        link = LinkDirection.from_params(p, rng(i))
        assert link.min_latency_us >= round(p.latency_ms * 1000)
        t = 0
        for _ in range(3000):
            t += int(g.integers(0, 3000))
            n = int(g.integers(0, 280))
            for a in link.transmit(t, n):
                assert isinstance(a, int) and a >= t + link.min_latency_us, (i, p)
    # the bound is tight for an empty packet on an idle channel
    link = LinkDirection(1000, rate_bytes_s=7200, overhead_bytes=10)
    assert link.min_latency_us == 1000 + math.floor(10 / 7200 * 1e6)
    assert link.transmit(0, 0) == [1000 + math.ceil(10 / 7200 * 1e6)]


# -------------------------------------------------------------------- jitter

J_US = 2000.0
N_JIT = 20_000
# (mean, variance, 4th central moment) of the jitter for scale j
MOMENTS = {
    "uniform": (0.5, 1 / 12, 1 / 80),
    "exponential": (1.0, 1.0, 9.0),
    "normal": (math.sqrt(2 / math.pi), 1 - 2 / math.pi, 3 - 4 / math.pi - 12 / math.pi ** 2),
}


@pytest.mark.parametrize("dist", sorted(MOMENTS))
def test_jitter_mean_and_variance_match_the_distribution(dist):
    link = LinkDirection(3000, rng=rng(1), jitter_us=J_US, jitter_dist=dist, in_order=False)
    ts, arr = delays(link, N_JIT)
    d = np.array([a[0] - t - 3000 for t, a in zip(ts, arr)], dtype=float)
    m1, m2, m4 = MOMENTS[dist]
    mean, var = m1 * J_US, m2 * J_US ** 2
    var_q = var + 1 / 12                           # rounding to whole microseconds
    se_mean = math.sqrt(var_q / N_JIT)
    se_var = math.sqrt((m4 - m2 ** 2) * J_US ** 4 / N_JIT)
    assert abs(d.mean() - mean) < 4 * se_mean, (d.mean(), mean, se_mean)
    assert abs(d.var() - var) < 4 * se_var + 1, (d.var(), var, se_var)
    assert d.min() >= 0
    if dist == "uniform":
        assert d.max() <= J_US
    # the wrong distribution at the same scale would be far outside
    for other, (o1, o2, _) in MOMENTS.items():
        if other != dist:
            assert (abs(d.mean() - o1 * J_US) > 10 * se_mean
                    or abs(d.var() - o2 * J_US ** 2) > 10 * se_var)


def test_no_jitter_means_constant_delay():
    link = LinkDirection(4321, rng=rng(3), jitter_us=0.0, jitter_dist="uniform")
    ts, arr = delays(link, 1000, spacing_us=13)
    assert all(a == [t + 4321] for t, a in zip(ts, arr))


def test_in_order_never_reorders_and_is_the_running_max_of_out_of_order():
    kw = dict(jitter_us=5000.0, jitter_dist="exponential")
    ooo = LinkDirection(1000, rng=rng(7), in_order=False, **kw)
    ino = LinkDirection(1000, rng=rng(7), in_order=True, **kw)
    ts = [i * 100 for i in range(5000)]                  # spacing << jitter
    a_ooo = np.array([ooo.transmit(t, 20)[0] for t in ts])
    a_ino = np.array([ino.transmit(t, 20)[0] for t in ts])
    assert np.all(np.diff(a_ino) >= 0)
    inversions = int(np.sum(np.diff(a_ooo) < 0))
    assert inversions > 1000                              # ~ half of neighbours swap
    np.testing.assert_array_equal(a_ino, np.maximum.accumulate(a_ooo))
    # with spacing >> jitter, out-of-order mode does not reorder at all
    wide = LinkDirection(1000, rng=rng(7), in_order=False, jitter_us=100.0, jitter_dist="uniform")
    a = [wide.transmit(i * 1000, 20)[0] for i in range(2000)]
    assert a == sorted(a)


# ---------------------------------------------------------------------- loss

def test_bernoulli_loss_rate_within_3_sigma_and_independent():
    p, n = 0.1, 20_000
    link = LinkDirection(0, rng=rng(2), loss=p)
    lost = np.array([not link.transmit(i * 10, 10) for i in range(n)])
    sd = math.sqrt(n * p * (1 - p))
    assert abs(lost.sum() - n * p) < 3 * sd
    assert link.lost_random == lost.sum() and link.lost_burst == 0
    assert link.delivered == n - lost.sum()
    # independence: P(lost | previous lost) is p as well
    cond = lost[1:][lost[:-1]]
    assert abs(cond.mean() - p) < 3 * math.sqrt(p * (1 - p) / cond.size)
    assert abs(loss_runs(lost).mean() - 1 / (1 - p)) < 0.05


@pytest.mark.parametrize("p,L", [(0.05, 4.0), (0.2, 10.0)])
def test_gilbert_elliott_stationary_loss_and_mean_burst(p, L):
    n = 100_000
    link = LinkDirection(0, rng=rng(4), loss=p, burst_len=L)
    assert link.ge_r == pytest.approx(1 / L)
    assert link.ge_s == pytest.approx(p / (L * (1 - p)))
    lost = np.array([not link.transmit(i * 10, 10) for i in range(n)])
    assert link.lost_burst == lost.sum() and link.lost_random == 0
    # the variance of the mean of a two-state chain is inflated by (1 + lam) / (1 - lam)
    lam = 1 - link.ge_r - link.ge_s
    se_rate = math.sqrt(p * (1 - p) / n * (1 + lam) / (1 - lam))
    assert abs(lost.mean() - p) < 4 * se_rate, (lost.mean(), p, se_rate)
    runs = loss_runs(lost)
    se_run = math.sqrt(L * (L - 1) / runs.size)           # geometric, mean L
    assert abs(runs.mean() - L) < 4 * se_run, (runs.mean(), L, se_run)
    # clearly bursty: far longer runs than independent loss at the same rate
    assert runs.mean() > 2 / (1 - p)


def test_gilbert_elliott_starts_stationary():
    """The first packet is lost with probability p (no warm-up transient)."""
    p, n = 0.2, 2000
    first = sum(not LinkDirection(0, rng=rng(s), loss=p, burst_len=5.0).transmit(0, 10)
                for s in range(n))
    assert abs(first - n * p) < 3 * math.sqrt(n * p * (1 - p))


def test_gilbert_elliott_parameter_checks():
    with pytest.raises(ValueError, match="burst_len"):
        LinkParams(loss=0.6, burst_len=1.2)               # needs L >= p / (1 - p) = 1.5
    with pytest.raises(ValueError, match="burst_len"):
        LinkParams(loss=0.1, burst_len=0.5)
    with pytest.raises(ValueError, match="loss"):
        LinkParams(loss=1.0, burst_len=3)
    LinkParams(loss=0.6, burst_len=1.5)


# ------------------------------------------------------ duplication, corruption

def test_duplication_and_corruption_rates():
    n, pd, pc, pl = 20_000, 0.05, 0.02, 0.1
    link = LinkDirection(500, rng=rng(5), duplicate=pd, corrupt=pc, loss=pl, rate_bytes_s=100_000,
                         overhead_bytes=10, in_order=False)
    pkt = bytes(range(40))
    air = math.ceil(50 / 100_000 * 1e6)
    n_dup = n_bad = n_copies = n_ok = 0
    for i in range(n):
        t = i * 1000
        out = link.transmit_packet(t, pkt)
        assert len(out) <= 2
        n_ok += bool(out)
        if len(out) == 2:
            n_dup += 1
            assert out[1][0] == out[0][0] + air             # one air time after the original
        for _, b in out:
            n_copies += 1
            n_bad += b != pkt
    # duplication and corruption are independent of loss and of each other
    assert abs(n_ok - n * (1 - pl)) < 3 * math.sqrt(n * pl * (1 - pl))
    assert abs(n_dup - n_ok * pd) < 3 * math.sqrt(n_ok * pd * (1 - pd))
    assert abs(n_bad - n_copies * pc) < 3 * math.sqrt(n_copies * pc * (1 - pc))
    assert link.duplicated == n_dup and link.corrupted == n_bad
    assert link.delivered == n_copies == n_ok + n_dup and link.lost_random == n - n_ok


def test_a_corrupted_packet_differs_in_exactly_one_byte():
    link = LinkDirection(0, rng=rng(6), corrupt=1.0, duplicate=0.5)
    positions = set()
    for i in range(3000):
        pkt = bytes((i * 7 + k) & 0xFF for k in range(1 + i % 60))
        for _, got in link.transmit_packet(i * 100, pkt):
            assert len(got) == len(pkt) and got != pkt
            diff = [k for k in range(len(pkt)) if got[k] != pkt[k]]
            assert len(diff) == 1
            positions.add(diff[0] / len(pkt))
    assert min(positions) == 0.0 and max(positions) > 0.95   # any byte can be hit
    # Delivery carries the same damage for callers that only had nbytes
    d = Delivery(0, True, 0.5, 0x0F)
    assert apply_corruption(b"\x00\x00\x00\x00", d) == b"\x00\x00\x0f\x00"
    assert apply_corruption(b"abc", Delivery(0, False)) == b"abc"


def test_transmit_deliver_and_transmit_packet_draw_the_same_stream():
    p = radio("telemetry-57k6")
    links = [LinkDirection.from_params(p, rng(9)) for _ in range(3)]
    pkt = b"x" * 33
    for i in range(3000):
        t = i * 3000
        a = links[0].transmit(t, len(pkt))
        b = [d.t_arrive_us for d in links[1].deliver(t, len(pkt))]
        c = [x[0] for x in links[2].transmit_packet(t, pkt)]
        assert a == b == c
    assert links[0].stats() == links[1].stats() == links[2].stats()


def test_common_random_numbers_across_loss_settings():
    """Each packet uses DRAWS_PER_PACKET uniforms whatever happens, so a packet
    delivered under both loss settings gets the same jitter."""
    kw = dict(jitter_us=3000.0, jitter_dist="normal", in_order=False)
    a = LinkDirection(100, rng=rng(8), loss=0.0, **kw)
    b = LinkDirection(100, rng=rng(8), loss=0.3, **kw)
    both = 0
    for i in range(2000):
        x, y = a.transmit(i * 50, 20), b.transmit(i * 50, 20)
        if y:
            assert x == y
            both += 1
    assert 1200 < both < 1600
    r = rng(8)
    r.random(DRAWS_PER_PACKET * 2000)
    assert r.random() == a.rng.random() == b.rng.random()   # exactly that many draws


@pytest.mark.parametrize("kw", [
    {},                                                                   # the default 10 ms link
    {"rate_bytes_s": 5000.0, "overhead_bytes": 6, "queue_limit_bytes": 200},
    {"blackouts_us": [(20_000, 30_000)], "jitter_dist": "uniform"},       # uniform with j = 0: no jitter
    {"trace_delays_us": [0, 500, None, 2500], "in_order": False},
    {"burst_len": 4.0},                                                   # Gilbert-Elliott, loss 0: drawn anyway
])
def test_a_direction_whose_draws_cannot_matter_draws_nothing_and_delivers_the_same(kw):
    """A direction with no jitter, loss, duplication or corruption skips its
    draws: every packet's fate is the same as with the draws made."""
    skip = LinkDirection(10_000, rng=rng(3), **kw)
    draw = LinkDirection(10_000, rng=rng(3), **kw)
    draw._draws = True
    pkt = bytes(range(40))
    for i in range(300):
        assert skip.transmit_packet(i * 700, pkt) == draw.transmit_packet(i * 700, pkt)
    assert skip.stats() == draw.stats()
    assert skip.sent == 300
    drew = skip.rng.random() != rng(3).random()
    assert drew == ("burst_len" in kw)


def test_a_direction_that_can_be_random_draws_for_every_packet():
    for kw in ({"jitter_us": 1.0, "jitter_dist": "uniform"}, {"loss": 0.01}, {"duplicate": 0.01}, {"corrupt": 0.01},
               {"trace_delays_us": [0, 10], "corrupt": 0.5}):
        d = LinkDirection(1000, rng=rng(4), **kw)
        for i in range(10):
            d.deliver(i * 100, 20)
        r = rng(4)
        r.random(DRAWS_PER_PACKET * 10)
        assert d.rng.random() == r.random(), kw


# ----------------------------------------------------------------- bandwidth

RATE, OVH, NB = 10_000.0, 10, 40          # air time (40 + 10) / 10000 s = 5000 us
AIR_US = 5000


def test_below_rate_no_queueing_delay_growth():
    link = LinkDirection(2000, rate_bytes_s=RATE, overhead_bytes=OVH)
    ts, arr = delays(link, 2000, spacing_us=6000, nbytes=NB)      # 83 % load
    d = [a[0] - t for t, a in zip(ts, arr)]
    assert set(d) == {2000 + AIR_US}
    assert link.max_queue_delay_us == 0
    # bursts of 3 back-to-back at 50 % average load: bounded, not growing
    link = LinkDirection(2000, rate_bytes_s=RATE, overhead_bytes=OVH)
    d = []
    for k in range(600):
        for _ in range(3):
            t = k * 30_000
            d.append(link.transmit(t, NB)[0] - t)
    assert d[:3] == d[-3:] == [2000 + AIR_US, 2000 + 2 * AIR_US, 2000 + 3 * AIR_US]
    assert link.max_queue_delay_us == 2 * AIR_US


def test_above_rate_delay_grows_linearly_with_the_predicted_slope():
    spacing, n = 4000, 1000                                        # 125 % load
    link = LinkDirection(2000, rate_bytes_s=RATE, overhead_bytes=OVH)
    ts, arr = delays(link, n, spacing_us=spacing, nbytes=NB)
    d = np.array([a[0] - t for t, a in zip(ts, arr)], dtype=float)
    slope_per_us = AIR_US / spacing - 1                             # queue delay per us of send time
    fit = np.polyfit(np.array(ts, dtype=float), d, 1)
    assert fit[0] == pytest.approx(slope_per_us, rel=1e-6)
    assert fit[1] == pytest.approx(2000 + AIR_US, abs=1)
    # and packet by packet: k * (air - spacing) of queueing
    k = np.arange(n)
    assert np.abs(d - (2000 + AIR_US + k * (AIR_US - spacing))).max() <= 1
    assert link.max_queue_delay_us == (n - 1) * (AIR_US - spacing)
    assert link.lost_queue == 0


def test_queue_limit_drops_tail():
    limit = 500                                       # 10 packets of 50 air bytes
    n, spacing = 4000, 2500                           # offered 2x the rate
    link = LinkDirection(0, rate_bytes_s=RATE, overhead_bytes=OVH, queue_limit_bytes=limit)
    ts, arr = delays(link, n, spacing_us=spacing, nbytes=NB)
    lost = sum(not a for a in arr)
    assert link.lost_queue == lost
    assert abs((n - lost) - n * spacing / AIR_US) <= limit / (NB + OVH) + 1
    # a packet is admitted only if the backlog plus itself fits the limit
    assert link.max_queue_delay_us <= (limit - (NB + OVH)) / RATE * 1e6
    assert link.max_queue_delay_us >= (limit - 2 * (NB + OVH)) / RATE * 1e6
    # deliveries still follow the channel: one air time apart once saturated
    got = [a[0] for a in arr if a]
    assert set(np.diff(got[-100:]).tolist()) == {AIR_US}
    # a big enough queue drops nothing
    big = LinkDirection(0, rate_bytes_s=RATE, overhead_bytes=OVH, queue_limit_bytes=10**9)
    delays(big, n, spacing_us=spacing, nbytes=NB)
    assert big.lost_queue == 0 and big.delivered == n


# ------------------------------------------------------------------ blackouts

def test_blackouts_drop_exactly_the_packets_sent_inside():
    outages_s = ((0.5, 0.1), (0.2, 0.05), (0.55, 0.1), (0.56, 0.02), (0.9, 0.0))  # overlapping, nested, empty
    p = LinkParams(latency_ms=3, blackouts=outages_s, in_order=False)
    link = LinkDirection.from_params(p, rng(0))
    inside = lambda t: 200_000 <= t < 250_000 or 500_000 <= t < 650_000
    n_in = 0
    for t in range(0, 1_000_000, 1000):
        out = link.transmit(t, 20)
        assert (out == []) == inside(t), t
        n_in += inside(t)
    for t in (199_999, 250_000, 650_000, 499_999):       # the edges: [start, start + duration)
        assert link.transmit(t, 20) == [t + 3000]
    for t in (200_000, 249_999, 649_999):
        assert link.transmit(t, 20) == []
        n_in += 1
    assert link.lost_blackout == n_in == 50 + 150 + 3
    assert sum(v for k, v in link.stats().items() if k.startswith("lost_") and k != "lost_blackout") == 0


# ---------------------------------------------------------------------- trace

TRACE = """# recorded on the bench, 2024-01-01
seq,t_send_us,t_arrive_us
10,0,12000
11,20000,
12,40000,-1

13,60000,70500
14,80000,95000
15,100000,110001
"""
TRACE_DELAYS = [12000, None, None, 10500, 15000, 10001]


def test_trace_loads(tmp_path):
    path = tmp_path / "radio.csv"
    path.write_text(TRACE)
    assert load_trace(path) == TRACE_DELAYS
    assert load_trace(str(path)) == TRACE_DELAYS


def test_trace_reproduces_its_delays_and_losses_exactly(tmp_path):
    path = tmp_path / "radio.csv"
    path.write_text(TRACE)
    # replayed at its own send times, the default in-order link gives the trace back
    link = LinkDirection.from_params(LinkParams(trace=path), rng(0))
    assert link.min_latency_us == 10001
    rows = [ln.split(",") for ln in TRACE.splitlines()[2:] if ln.strip()]
    for seq, ts, ta in rows:
        out = link.transmit(int(ts), 30)
        assert out == ([] if ta in ("", "-1") else [int(ta)])
    assert link.lost_trace == 2 and link.delivered == 4
    # cycling over a longer run, at other send times
    link = LinkDirection.from_params(LinkParams(trace=path, in_order=False), rng(0))
    for i in range(100):
        t = 7 + i * 3001
        want = TRACE_DELAYS[i % len(TRACE_DELAYS)]
        assert link.transmit(t, 30) == ([] if want is None else [t + want])
    assert link.lost_trace == 2 * 16 + 2 and link.lost_random == 0
    # a trace excludes the parametric delay and loss
    with pytest.raises(ValueError, match="trace"):
        LinkParams(trace=path, loss=0.1)


@pytest.mark.parametrize("body,lineno,what", [
    ("seq,t_send,t_arrive_us\n0,0,1\n", 1, "header"),
    ("seq,t_send_us,t_arrive_us\n0,0,10\n1,100,200\n2,2000", 4, "3 comma-separated"),   # truncated
    ("seq,t_send_us,t_arrive_us\n0,0,10\n1,100,2x0\n", 3, "integers"),
    ("seq,t_send_us,t_arrive_us\n0,0,10\n2,100,200\n", 3, "seq 2 does not follow 0"),
    ("seq,t_send_us,t_arrive_us\n0,500,10\n", 2, "before t_send_us"),
    ("seq,t_send_us,t_arrive_us\n0,500,600\n1,400,700\n", 3, "back in time"),
    ("seq,t_send_us,t_arrive_us\n0,0,10,11\n", 2, "3 comma-separated"),
    ("seq,t_send_us,t_arrive_us\n0,-5,10\n", 2, "negative"),
])
def test_malformed_trace_raises_one_line_value_error(tmp_path, body, lineno, what):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(ValueError) as ei:
        load_trace(path)
    msg = str(ei.value)
    assert f"{path}:{lineno}:" in msg and what in msg, msg
    assert "\n" not in msg
    with pytest.raises(ValueError):
        LinkDirection.from_params(LinkParams(trace=path), rng(0))


@pytest.mark.parametrize("body,what", [("", "empty"), ("# only a comment\n", "empty"),
                                       ("seq,t_send_us,t_arrive_us\n", "no packet rows")])
def test_empty_trace_raises(tmp_path, body, what):
    path = tmp_path / "empty.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=what) as ei:
        load_trace(path)
    assert str(path) in str(ei.value) and "\n" not in str(ei.value)
    with pytest.raises(ValueError, match="cannot read"):
        load_trace(tmp_path / "missing.csv")


# ------------------------------------------------------------ reproducibility

def _run(link, n=3000):
    g = np.random.default_rng(123)                 # the traffic, the same for every link
    out, t = [], 0
    for _ in range(n):
        t += int(g.integers(100, 20_000))
        out.append(link.transmit(t, int(g.integers(10, 120))))
    return out


def test_same_seed_same_arrivals_different_seed_differs():
    p = radio("telemetry-57k6")
    a = LinkDirection.from_params(p, rng(42))
    b = LinkDirection.from_params(p, rng(42))
    c = LinkDirection.from_params(p, rng(43))
    ra, rb, rc = _run(a), _run(b), _run(c)
    assert ra == rb and a.stats() == b.stats()
    assert ra != rc
    # through the config-facing builder: both directions seeded from one SeedSequence
    up1, down1 = make_links_from_params(p, p, np.random.SeedSequence(7))
    up2, down2 = make_links_from_params(p, p, np.random.SeedSequence(7))
    up3, _ = make_links_from_params(p, p, np.random.SeedSequence(8))
    r_up1, r_up2, r_down1 = _run(up1), _run(up2), _run(down1)
    assert r_up1 == r_up2 and _run(down2) == r_down1
    assert r_up1 != r_down1 and r_up1 != _run(up3)


def test_presets_are_usable():
    assert PRESETS["radio-2g4"].rate_bytes_s == 125_000
    t = PRESETS["telemetry-57k6"]
    assert t.rate_bytes_s == 7200 and t.overhead_bytes == 12 and t.queue_limit_bytes == 1850
    for name in PRESETS:
        link = LinkDirection.from_params(radio(name), rng(0))
        _run(link, 2000)
        s = link.stats()
        assert s["sent"] == 2000, name
        lost = sum(v for k, v in s.items() if k.startswith("lost_"))
        assert s["delivered"] - s["duplicated"] + lost == s["sent"], name


PRESET_FIELDS = {"rate_bytes_s", "overhead_bytes", "queue_limit_bytes"}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_a_preset_sets_its_three_fields_and_nothing_else(name):
    """Through the scenario: a preset on the uplink changes exactly the air
    rate, the overhead and the queue limit of that direction, to the preset's;
    latency, jitter, loss, duplicates and corruption stay the scenario's, and
    the downlink is untouched. A value the scenario sets itself wins."""
    assert {f.name for f in dataclasses.fields(PRESETS[name])} == PRESET_FIELDS
    link = {"uplink_latency_ms": 7.0,
            "uplink": {"jitter_ms": 3.0, "jitter_dist": "normal", "loss": 0.05, "burst_len": 2.0,
                       "duplicate": 0.01, "corrupt": 0.002}}
    plain = load_config("hover", {"link": link})
    with_preset = load_config("hover", {"link": {**link, "uplink": {**link["uplink"], "preset": name}}})
    before, after = link_params(plain, "uplink"), link_params(with_preset, "uplink")
    changed = {f.name for f in dataclasses.fields(LinkParams)
               if getattr(before, f.name) != getattr(after, f.name)}
    pr = PRESETS[name]
    assert changed == PRESET_FIELDS - ({"queue_limit_bytes"} if pr.queue_limit_bytes is None else set())
    assert (after.rate_bytes_s, after.overhead_bytes, after.queue_limit_bytes) == \
        (pr.rate_bytes_s, pr.overhead_bytes, pr.queue_limit_bytes)
    assert (after.latency_ms, after.jitter_ms, after.jitter_dist, after.loss, after.burst_len,
            after.duplicate, after.corrupt) == (7.0, 3.0, "normal", 0.05, 2.0, 0.01, 0.002)
    assert link_params(with_preset, "downlink") == link_params(plain, "downlink")
    own = load_config("hover", {"link": {"uplink": {"preset": name, "rate_bytes_s": 1000.0,
                                                    "overhead_bytes": 3, "queue_limit_bytes": 500}}})
    p = link_params(own, "uplink")
    assert (p.rate_bytes_s, p.overhead_bytes, p.queue_limit_bytes) == (1000.0, 3, 500)


def test_params_validation():
    with pytest.raises(ValueError, match="jitter_dist"):
        LinkParams(jitter_ms=1.0)
    with pytest.raises(ValueError, match="jitter_dist"):
        LinkParams(jitter_ms=1.0, jitter_dist="gamma")
    with pytest.raises(ValueError, match="queue_limit_bytes needs rate_bytes_s"):
        LinkParams(queue_limit_bytes=1000)
    with pytest.raises(ValueError, match="probability"):
        LinkParams(duplicate=1.5)
    with pytest.raises(ValueError, match="latency"):
        LinkDirection(-1)
    with pytest.raises(ValueError, match="blackout"):
        LinkParams(blackouts=((1.0, -0.5),))
    p = LinkParams(blackouts=[[1, 2]])                  # YAML lists become tuples
    assert p.blackouts == ((1.0, 2.0),) and hash(p)


def test_delay_line_unchanged():
    dl = DelayLine()
    dl.push(30, "c")
    dl.push(10, "a")
    dl.push(10, "b")
    assert dl.next_time() == 10 and len(dl) == 3
    assert dl.pop_due(10) == ["a", "b"] and dl.pop_due(29) == [] and dl.pop_due(30) == ["c"]
    assert dl.next_time() is None


@pytest.mark.parametrize("in_order", [True, False])
@pytest.mark.parametrize("latency_us", [0, 1000, 12_345])
def test_a_plain_link_transmits_as_the_general_model(in_order, latency_us):
    """transmit_packet's shortcut for a fixed-delay link (LinkDirection._plain)
    gives deliver()'s arrivals, bytes and counters, also for back-dated and
    out-of-order send times; a link with anything more takes the general path."""
    fast = LinkDirection(latency_us, in_order=in_order)
    slow = LinkDirection(latency_us, in_order=in_order)
    assert fast._plain
    slow._plain = False
    r = np.random.default_rng(5)
    for i in range(3000):
        t = int(i * 2000 + r.integers(-30_000, 30_000))
        pkt = bytes(r.integers(0, 256, int(r.integers(1, 80))).tolist())
        assert fast.transmit_packet(t, pkt) == slow.transmit_packet(t, pkt)
    assert fast.stats() == slow.stats() and fast._last_arrival == slow._last_arrival
    for kw in (dict(jitter_us=100.0, jitter_dist="uniform"), dict(loss=0.1), dict(duplicate=0.1),
               dict(corrupt=0.1), dict(rate_bytes_s=1e4), dict(blackouts_us=[(1000, 2000)]),
               dict(trace_delays_us=[5, None, 7])):
        assert not LinkDirection(latency_us, in_order=in_order, **kw)._plain, kw
