"""The emulated radio link, one :class:`LinkDirection` per direction.

A direction decides, for each packet handed to it at send time ``t_send_us``
(integer microseconds of the vehicle clock), when (if ever) it arrives:

* :meth:`LinkDirection.transmit` ``(t_send_us, nbytes) -> list[int]``: arrival
  times only (empty: lost; two entries: duplicated). Corruption is ignored.
* :meth:`LinkDirection.deliver` ``(t_send_us, nbytes) -> list[Delivery]``: the
  same, each arrival flagged ``corrupt`` (with the byte to damage).
* :meth:`LinkDirection.transmit_packet` ``(t_send_us, packet) ->
  list[tuple[int, bytes]]``: arrival times with the bytes as they arrive
  (a corrupted copy differs from ``packet`` in exactly one byte).

All three run the same model and make the same random draws, so which one a
caller uses does not change the run. :class:`DelayLine` holds packets in
flight and releases them when due.

Reproducibility
---------------
Every random draw is made inside ``transmit``/``deliver``/``transmit_packet``,
in the order packets are handed in, from the direction's own injected
``numpy.random.Generator``. Each packet consumes exactly :data:`DRAWS_PER_PACKET`
uniforms in one ``rng.random`` call, whatever happens to it and whatever the
configuration, so e.g. changing the loss rate does not shift the jitter drawn
for later packets (common random numbers across configurations). A direction
in which no draw can change anything (no jitter, loss, duplication or
corruption: a fixed delay, a rate, a trace, blackouts) draws nothing: its
stream is its own, and no packet's fate reads it (about 1 us a packet saved).

The model of one packet (in this order)
---------------------------------------
1. **Blackout**: a packet *sent* inside a scheduled outage
   ``start_us <= t_send_us < start_us + duration_us`` is lost
   (``lost_blackout``); it does not occupy the channel.
2. **Bandwidth / send queue** (``rate_bytes_s`` set): the packet occupies the
   channel for ``air = (nbytes + overhead_bytes) / rate_bytes_s`` seconds,
   starting when the channel is free (after the previous packet) or at
   ``t_send_us``, whichever is later; the wait is the queueing delay (largest
   one in ``max_queue_delay_us``). With ``queue_limit_bytes`` set, a packet
   that would make the backlog (air bytes, overhead included, not yet sent at
   ``t_send_us``) exceed the limit is dropped (drop-tail, ``lost_queue``) and
   does not occupy the channel. ``rate_bytes_s=None``: unlimited, ``air = 0``.
3. **Loss on the air** (packets that were transmitted): independent Bernoulli
   with probability ``loss`` (``lost_random``), or bursty Gilbert-Elliott when
   ``burst_len`` is set (``lost_burst``), or the trace's losses
   (``lost_trace``).
4. **Delay**: ``arrival = end of transmission + latency + (jitter | trace delay)``
   in whole microseconds (end of transmission rounded up, jitter to the
   nearest). Jitter (>= 0) is ``none``; ``uniform`` on
   ``[0, j]``; ``exponential`` with mean ``j``; ``normal``: half-normal
   ``|N(0, j^2)|`` (a normal truncated at 0; mean ``j*sqrt(2/pi)``, variance
   ``j^2 (1 - 2/pi)``). With ``in_order=True`` (default, as most radios
   deliver) a packet never overtakes an earlier one of the same direction:
   ``arrival = max(own, previous arrival)``; with ``in_order=False`` jitter
   larger than the packet spacing reorders.
   "Earlier" means handed in earlier: callers hand packets in in send-time
   order (a back-dated send after a later one is held behind it).
5. **Duplication** (probability ``duplicate`` per delivered packet): a second
   copy arrives one packet air time after the original (at least 1 us later);
   it occupies the channel for one more air time, like a link-layer
   retransmission.
6. **Corruption** (probability ``corrupt`` per delivered copy, independently):
   one byte of the copy is XORed with a nonzero mask, both drawn from the
   stream, so the copy differs from the original in exactly one byte.

Every arrival satisfies ``arrival >= t_send_us + min_latency_us``, where
:attr:`LinkDirection.min_latency_us` = fixed latency + air time of an empty
packet (overhead only, rounded down) + the smallest delay of the trace. The
lockstep vehicle uses it as the earliest possible arrival delay.

Gilbert-Elliott burst loss
--------------------------
Two-state Markov chain over the packets put on the air, Good (delivered) and
Bad (lost). With ``p`` = ``loss`` (stationary loss rate) and ``L`` =
``burst_len`` (mean number of consecutive packets lost in the Bad state)::

    P(Bad -> Good) = r = 1 / L
    P(Good -> Bad) = s = p * r / (1 - p) = p / (L * (1 - p))

so that the stationary probability of Bad is ``s / (s + r) = p`` and a Bad run
is geometric with mean ``1 / r = L`` (mean Good run ``1/s = L (1-p) / p``).
Requires ``0 <= p < 1``, ``L >= 1`` and ``s <= 1`` i.e. ``L >= p / (1 - p)``.
``L = 1 / (1 - p)`` is the same process as independent loss. The first packet's
state is drawn from the stationary distribution, so the rate is ``p`` from the
start.

Trace files
-----------
Instead of the parametric delay and loss, a direction can replay a per-packet
trace recorded from a real radio. The file is CSV, UTF-8, one packet a line::

    # optional comment lines start with '#'; blank lines are ignored
    seq,t_send_us,t_arrive_us
    0,0,10234
    1,20000,
    2,40000,-1
    3,60000,71012

* the first non-comment line is the header, exactly ``seq,t_send_us,t_arrive_us``;
* ``seq``: integers, consecutive (each row is the previous one plus one; the
  first may be any integer), so a missing line is detected;
* ``t_send_us``: integer microseconds, non-decreasing;
* ``t_arrive_us``: integer microseconds, ``>= t_send_us``, or empty or ``-1``
  when the packet was lost. Both times must be on one clock (or synchronised
  clocks: subtract a known offset first).

The delay applied to the k-th packet put on the air is
``t_arrive_us - t_send_us`` of row ``k mod n`` (rows in file order, cycling
when the run is longer than the trace); a lost row loses the packet. The send
times of the trace are not otherwise used. With a trace, ``latency_ms`` is an
extra fixed offset (normally 0) and ``jitter_ms``, ``loss`` and ``burst_len``
must be 0/None; blackouts, bandwidth, duplication and corruption still apply
when set (a trace already contains the real radio's queueing: leave
``rate_bytes_s`` unset unless you mean to add more). To make one from your own
logs, log the MAVLink sequence number and a timestamp on both ends, join the
two logs on the sequence number, and write a row for every packet sent (empty
``t_arrive_us`` for those never received). :func:`load_trace` reads it.
"""
from __future__ import annotations

import bisect
import heapq
import math
import os
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any, NamedTuple, Sequence

import numpy as np

__all__ = [
    "DRAWS_PER_PACKET", "JITTER_DISTS", "PRESETS", "TRACE_HEADER",
    "Delivery", "DelayLine", "LinkDirection", "LinkParams", "RadioPreset",
    "apply_corruption", "load_trace", "make_links", "make_links_from_params",
]

#: uniforms drawn per packet: [loss/GE, duplicate, jitter,
#: corrupt, byte, mask (original), corrupt, byte, mask (duplicate)]
DRAWS_PER_PACKET = 9
#: the uniforms of a direction whose draws cannot matter (``LinkDirection._draws`` false):
#: every comparison against a zero probability is false whatever the value
_NO_DRAWS = (0.0,) * DRAWS_PER_PACKET
JITTER_DISTS = ("none", "uniform", "exponential", "normal")
TRACE_HEADER = ("seq", "t_send_us", "t_arrive_us")

_STD_NORMAL = NormalDist()
_EPS_US = 1e-6       # float slack before rounding a transmission end up


class Delivery(NamedTuple):
    """One copy of a packet arriving at ``t_arrive_us``.

    When ``corrupt`` is true, the byte at index ``int(byte_u * len(packet))``
    is to be XORed with ``xor_mask`` (1..255); see :func:`apply_corruption`.
    """
    t_arrive_us: int
    corrupt: bool
    byte_u: float = 0.0
    xor_mask: int = 0


def apply_corruption(packet: bytes, d: Delivery) -> bytes:
    """``packet`` as delivered by ``d``: unchanged, or with one byte flipped."""
    if not d.corrupt or not packet:
        return packet
    i = min(int(d.byte_u * len(packet)), len(packet) - 1)
    b = bytearray(packet)
    b[i] ^= d.xor_mask
    return bytes(b)


# --------------------------------------------------------------------- params

@dataclass(frozen=True)
class LinkParams:
    """One direction of the link, in configuration units (ms, s, bytes/s).

    See the module docstring for the model. Defaults: an ideal link (no
    latency, no loss, unlimited rate).
    """
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    jitter_dist: str = "none"           # none | uniform | exponential | normal
    in_order: bool = True
    loss: float = 0.0                   # stationary loss probability
    burst_len: float | None = None      # None: independent loss; else Gilbert-Elliott
    duplicate: float = 0.0
    corrupt: float = 0.0
    rate_bytes_s: float | None = None   # None: unlimited
    overhead_bytes: int = 0             # framing added on the air per packet
    queue_limit_bytes: int | None = None
    blackouts: tuple[tuple[float, float], ...] = ()   # (start_s, duration_s)
    trace: str | os.PathLike | None = None

    def __post_init__(self):
        # normalise blackouts to a tuple of float pairs (YAML gives lists)
        try:
            bo = tuple((float(a), float(b)) for a, b in self.blackouts)
        except (TypeError, ValueError):
            raise ValueError("link blackouts must be a list of (start_s, duration_s) pairs") from None
        object.__setattr__(self, "blackouts", bo)
        _check_model(
            latency_us=self.latency_ms * 1000.0, jitter_us=self.jitter_ms * 1000.0,
            jitter_dist=self.jitter_dist, loss=self.loss, burst_len=self.burst_len,
            duplicate=self.duplicate, corrupt=self.corrupt, rate_bytes_s=self.rate_bytes_s,
            overhead_bytes=self.overhead_bytes, queue_limit_bytes=self.queue_limit_bytes,
            blackouts=bo, has_trace=self.trace is not None, units="ms")


def _check_model(*, latency_us, jitter_us, jitter_dist, loss, burst_len, duplicate, corrupt,
                 rate_bytes_s, overhead_bytes, queue_limit_bytes, blackouts, has_trace,
                 units="us") -> None:
    def bad(msg):
        raise ValueError(f"link: {msg}")

    if not (math.isfinite(latency_us) and latency_us >= 0):
        bad(f"latency must be >= 0 {units}")
    if jitter_dist not in JITTER_DISTS:
        bad(f"jitter_dist must be one of {', '.join(JITTER_DISTS)}, got {jitter_dist!r}")
    if not (math.isfinite(jitter_us) and jitter_us >= 0):
        bad(f"jitter must be >= 0 {units}")
    if jitter_us > 0 and jitter_dist == "none":
        bad("jitter > 0 needs a jitter_dist (uniform, exponential or normal)")
    for name, v in (("loss", loss), ("duplicate", duplicate), ("corrupt", corrupt)):
        if not (0.0 <= v <= 1.0):
            bad(f"{name} must be a probability in [0, 1], got {v}")
    if burst_len is not None:
        if not (math.isfinite(burst_len) and burst_len >= 1.0):
            bad(f"burst_len must be >= 1 packet, got {burst_len}")
        if loss >= 1.0:
            bad("loss must be < 1 with burst_len (Gilbert-Elliott)")
        if loss > 0 and loss / (burst_len * (1.0 - loss)) > 1.0:
            bad(f"burst_len {burst_len} too short for loss {loss}: needs burst_len >= "
                f"loss / (1 - loss) = {loss / (1.0 - loss):.6g}")
    if rate_bytes_s is not None and not (math.isfinite(rate_bytes_s) and rate_bytes_s > 0):
        bad("rate_bytes_s must be > 0 (or None for unlimited)")
    if overhead_bytes < 0 or int(overhead_bytes) != overhead_bytes:
        bad("overhead_bytes must be an integer >= 0")
    if queue_limit_bytes is not None:
        if rate_bytes_s is None:
            bad("queue_limit_bytes needs rate_bytes_s (an unlimited link never queues)")
        if queue_limit_bytes <= 0:
            bad("queue_limit_bytes must be > 0 (or None for no limit)")
    for a, b in blackouts:
        if not (math.isfinite(a) and math.isfinite(b) and a >= 0 and b >= 0):
            bad(f"blackout ({a}, {b}): start and duration must be >= 0")
    if has_trace and (jitter_us > 0 or loss > 0 or burst_len is not None):
        bad("a trace replaces jitter and loss: leave jitter, loss and burst_len unset")


# ---------------------------------------------------------------------- trace

def load_trace(path: str | os.PathLike) -> list[int | None]:
    """Per-packet delays in microseconds (``None``: lost) of a trace file.

    See the module docstring for the format. Raises ``ValueError`` with one
    line naming the file and line on anything malformed or truncated.
    """
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8", newline="") as f:
            text = f.read()
    except UnicodeDecodeError as e:
        raise ValueError(f"{p}: link trace is not UTF-8 text ({e.reason})") from None
    except OSError as e:
        raise ValueError(f"{p}: cannot read link trace ({e.strerror or e})") from None

    def bad(lineno, msg):
        raise ValueError(f"{p}:{lineno}: link trace: {msg}")

    delays: list[int | None] = []
    header_seen = False
    prev_seq = prev_send = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [x.strip() for x in line.split(",")]
        if not header_seen:
            if tuple(fields) != TRACE_HEADER:
                bad(lineno, f"header must be {','.join(TRACE_HEADER)!r}, got {line[:60]!r}")
            header_seen = True
            continue
        if len(fields) != 3:
            bad(lineno, f"expected 3 comma-separated fields (seq,t_send_us,t_arrive_us), "
                        f"got {len(fields)}: {line[:60]!r}")
        try:
            seq = int(fields[0])
            t_send = int(fields[1])
            t_arr = None if fields[2] in ("", "-1") else int(fields[2])
        except ValueError:
            bad(lineno, f"fields must be integers (t_arrive_us may be empty or -1): {line[:60]!r}")
        if prev_seq is not None and seq != prev_seq + 1:
            bad(lineno, f"seq {seq} does not follow {prev_seq} (rows must be consecutive)")
        if t_send < 0:
            bad(lineno, f"t_send_us {t_send} is negative")
        if prev_send is not None and t_send < prev_send:
            bad(lineno, f"t_send_us {t_send} goes back in time (previous {prev_send})")
        if t_arr is not None and t_arr < t_send:
            bad(lineno, f"t_arrive_us {t_arr} is before t_send_us {t_send}")
        delays.append(None if t_arr is None else t_arr - t_send)
        prev_seq, prev_send = seq, t_send
    if not header_seen:
        raise ValueError(f"{p}: link trace is empty (expected header {','.join(TRACE_HEADER)!r})")
    if not delays:
        raise ValueError(f"{p}: link trace has a header but no packet rows")
    return delays


# ------------------------------------------------------------------ direction

_COUNTERS = ("sent", "delivered", "lost_random", "lost_burst", "lost_trace", "lost_blackout",
             "lost_queue", "duplicated", "corrupted", "bytes_sent", "max_queue_delay_us")


class LinkDirection:
    """One direction of the emulated radio link (see the module docstring).

    ``LinkDirection(latency_us)`` alone is a fixed-latency, lossless, unlimited
    link. Units here are microseconds and bytes; :meth:`from_params` takes a
    :class:`LinkParams` in configuration units.
    """

    def __init__(self, latency_us: float = 0, *, rng: np.random.Generator | None = None,
                 jitter_us: float = 0.0, jitter_dist: str = "none", in_order: bool = True,
                 loss: float = 0.0, burst_len: float | None = None,
                 duplicate: float = 0.0, corrupt: float = 0.0,
                 rate_bytes_s: float | None = None, overhead_bytes: int = 0,
                 queue_limit_bytes: int | None = None,
                 blackouts_us: Sequence[tuple[int, int]] = (),
                 trace_delays_us: Sequence[int | None] | None = None):
        blackouts_us = tuple((int(a), int(b)) for a, b in blackouts_us)
        _check_model(latency_us=float(latency_us), jitter_us=float(jitter_us),
                     jitter_dist=jitter_dist, loss=loss, burst_len=burst_len,
                     duplicate=duplicate, corrupt=corrupt, rate_bytes_s=rate_bytes_s,
                     overhead_bytes=overhead_bytes, queue_limit_bytes=queue_limit_bytes,
                     blackouts=blackouts_us, has_trace=trace_delays_us is not None)
        if trace_delays_us is not None:
            trace_delays_us = [None if d is None else int(d) for d in trace_delays_us]
            if not trace_delays_us:
                raise ValueError("link: the trace has no packets")
            if any(d is not None and d < 0 for d in trace_delays_us):
                raise ValueError("link: trace delays must be >= 0")
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.fixed_latency_us = int(round(latency_us))
        self.jitter_us = float(jitter_us)
        self.jitter_dist = jitter_dist
        self.in_order = bool(in_order)
        self.loss = float(loss)
        self.burst_len = None if burst_len is None else float(burst_len)
        self.duplicate = float(duplicate)
        self.corrupt = float(corrupt)
        self.rate_bytes_s = None if rate_bytes_s is None else float(rate_bytes_s)
        self.overhead_bytes = int(overhead_bytes)
        self.queue_limit_bytes = None if queue_limit_bytes is None else int(queue_limit_bytes)
        merged: list[list[int]] = []                # disjoint [start, end) outages
        for a, e in sorted((a, a + b) for a, b in blackouts_us if b > 0):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], e)
            else:
                merged.append([a, e])
        self._bo_start = [a for a, _ in merged]
        self._bo_end = [e for _, e in merged]
        self._trace = trace_delays_us
        self._trace_i = 0
        if self.burst_len is not None:          # Gilbert-Elliott, see module docstring
            self.ge_r = 1.0 / self.burst_len
            self.ge_s = self.loss * self.ge_r / (1.0 - self.loss)
        else:
            self.ge_r = self.ge_s = None
        self._ge_bad: bool | None = None        # None: chain not started
        self._free_us = -math.inf               # float time the channel becomes free
        self._last_arrival: int | None = None
        # minimum delay from send to arrival, see min_latency_us
        air_min = (self.overhead_bytes * 1e6 / self.rate_bytes_s) if self.rate_bytes_s else 0.0
        trace_min = 0
        if self._trace is not None:
            ds = [d for d in self._trace if d is not None]
            trace_min = min(ds) if ds else 0
        self._min_latency_us = self.fixed_latency_us + math.floor(air_min) + trace_min
        # whether any draw can matter (see Reproducibility); the model's parameters never change
        jitter = self.jitter_dist != "none" and self.jitter_us != 0.0 and self._trace is None
        lossy = self._trace is None and (self.loss > 0.0 or self.ge_r is not None)
        self._draws = jitter or lossy or self.duplicate > 0.0 or self.corrupt > 0.0
        # a fixed delay and nothing else (no draw, no rate, no trace, no blackout): every packet
        # arrives once, intact, at t + latency (in order: not before the one before), which
        # transmit_packet computes without the general model's steps (a pose's two packets
        # cost 6 us through them on the 500 Hz loop)
        self._plain = (not self._draws and self.rate_bytes_s is None and self._trace is None
                       and not self._bo_start)
        for name in _COUNTERS:
            setattr(self, name, 0)

    # ------------------------------------------------------------ construction
    @classmethod
    def from_params(cls, params: LinkParams, rng: np.random.Generator) -> "LinkDirection":
        """A direction from configuration units; ``params.trace`` is loaded here."""
        trace = load_trace(params.trace) if params.trace is not None else None
        return cls(
            params.latency_ms * 1000.0, rng=rng, jitter_us=params.jitter_ms * 1000.0,
            jitter_dist=params.jitter_dist, in_order=params.in_order, loss=params.loss,
            burst_len=params.burst_len, duplicate=params.duplicate, corrupt=params.corrupt,
            rate_bytes_s=params.rate_bytes_s, overhead_bytes=params.overhead_bytes,
            queue_limit_bytes=params.queue_limit_bytes,
            blackouts_us=[(round(a * 1e6), round(b * 1e6)) for a, b in params.blackouts],
            trace_delays_us=trace)

    # -------------------------------------------------------------- properties
    @property
    def fixed_delay_only(self) -> bool:
        """Whether every packet arrives once, intact, exactly ``min_latency_us``
        after it is sent, in send order: no draw, no rate, no trace, no
        blackout (the model's parameters never change)."""
        return self._plain

    @property
    def min_latency_us(self) -> int:
        """Lower bound on ``arrival - t_send_us`` of every packet (earliest arrival delay)."""
        return self._min_latency_us

    @property
    def latency_us(self) -> int:
        """Deprecated alias of :attr:`min_latency_us`."""
        return self._min_latency_us

    @property
    def bytes(self) -> int:
        """Alias of ``bytes_sent``."""
        return self.bytes_sent

    def stats(self) -> dict:
        """The counters, as a plain dict.

        ``sent``: packets handed in; ``bytes_sent``: their bytes (without
        overhead, lost ones included); ``delivered``: copies returned
        (duplicates included), so ``sent == delivered - duplicated + lost_*``;
        ``corrupted``: copies flagged corrupt; ``max_queue_delay_us``: longest
        wait for the channel.
        """
        return {name: getattr(self, name) for name in _COUNTERS}

    # ------------------------------------------------------------------- model
    def _in_blackout(self, t_us: int) -> bool:
        i = bisect.bisect_right(self._bo_start, t_us) - 1
        return i >= 0 and t_us < self._bo_end[i]

    def _jitter(self, u: float) -> float:
        j = self.jitter_us
        dist = self.jitter_dist
        if dist == "none" or j == 0.0:
            return 0.0
        if dist == "uniform":
            return j * u
        if dist == "exponential":
            return -j * math.log1p(-u)          # u in [0, 1)
        # half-normal |N(0, j^2)| by inversion; 0.5 * (1 - u) lies in (0, 0.5]
        return -j * _STD_NORMAL.inv_cdf(0.5 * (1.0 - u))

    def deliver(self, t_send_us: int, nbytes: int) -> list[Delivery]:
        """Copies of one packet of ``nbytes`` sent at ``t_send_us`` (empty: lost)."""
        t_send_us = int(t_send_us)
        u = self.rng.random(DRAWS_PER_PACKET).tolist() if self._draws else _NO_DRAWS
        self.sent += 1
        self.bytes_sent += nbytes

        # 1. blackout
        if self._bo_start and self._in_blackout(t_send_us):
            self.lost_blackout += 1
            return []

        # 2. send queue and air time
        rate = self.rate_bytes_s
        if rate is not None:
            air_bytes = nbytes + self.overhead_bytes
            air = air_bytes * 1e6 / rate
            free = self._free_us
            if self.queue_limit_bytes is not None:
                backlog = (free - t_send_us) * rate / 1e6 if free > t_send_us else 0.0
                if backlog + air_bytes > self.queue_limit_bytes + 1e-9:
                    self.lost_queue += 1
                    return []
            start = free if free > t_send_us else float(t_send_us)
            end = start + air
            self._free_us = end
            qd = math.ceil(start - t_send_us - _EPS_US)
            if qd > self.max_queue_delay_us:
                self.max_queue_delay_us = qd
            t_end = max(math.ceil(end - _EPS_US), t_send_us)
        else:
            air = 0.0
            t_end = t_send_us

        # 3. loss on the air, 4. delay
        if self._trace is not None:
            d = self._trace[self._trace_i]
            self._trace_i = (self._trace_i + 1) % len(self._trace)
            if d is None:
                self.lost_trace += 1
                return []
            delay = d
        else:
            if self.ge_r is not None:
                if self._ge_bad is None:                       # stationary start
                    bad = u[0] < self.loss
                elif self._ge_bad:
                    bad = not (u[0] < self.ge_r)
                else:
                    bad = u[0] < self.ge_s
                self._ge_bad = bad
                if bad:
                    self.lost_burst += 1
                    return []
            elif u[0] < self.loss:
                self.lost_random += 1
                return []
            delay = math.floor(self._jitter(u[2]) + 0.5)

        t_arr = t_end + self.fixed_latency_us + delay
        t_arr = max(t_arr, t_send_us + self._min_latency_us)   # guaranteed, whatever the rounding
        if self.in_order and self._last_arrival is not None and t_arr < self._last_arrival:
            t_arr = self._last_arrival
        out = [Delivery(t_arr, u[3] < self.corrupt, u[4], 1 + min(int(u[5] * 255), 254))]

        # 5. duplication
        if u[1] < self.duplicate:
            t_dup = t_arr + max(1, math.ceil(air - _EPS_US))
            if rate is not None:
                self._free_us += air
            out.append(Delivery(t_dup, u[6] < self.corrupt, u[7], 1 + min(int(u[8] * 255), 254)))
            self.duplicated += 1
        if self.in_order:
            self._last_arrival = out[-1].t_arrive_us
        self.delivered += len(out)
        # 6. corruption (counted; applied by the caller or transmit_packet)
        for d in out:
            if d.corrupt:
                self.corrupted += 1
        return out

    def transmit(self, t_send_us: int, nbytes: int) -> list[int]:
        """Arrival times of one packet sent at ``t_send_us`` (corruption ignored)."""
        return [d.t_arrive_us for d in self.deliver(t_send_us, nbytes)]

    def transmit_packet(self, t_send_us: int, packet: bytes) -> list[tuple[int, bytes]]:
        """``(arrival time, bytes as received)`` of each copy of ``packet``."""
        if self._plain:             # what deliver() gives such a link, its counters included
            t_arr = int(t_send_us) + self.fixed_latency_us
            self.sent += 1
            self.bytes_sent += len(packet)
            if self.in_order:
                last = self._last_arrival
                if last is not None and t_arr < last:
                    t_arr = last
                self._last_arrival = t_arr
            self.delivered += 1
            return [(t_arr, packet)]
        return [(d.t_arrive_us, apply_corruption(packet, d))
                for d in self.deliver(t_send_us, len(packet))]


class DelayLine:
    """Packets in flight, released in arrival order (ties in send order)."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Any]] = []
        self._n = 0

    def push(self, t_arrive_us: int, item: Any) -> None:
        heapq.heappush(self._heap, (t_arrive_us, self._n, item))
        self._n += 1

    def next_time(self) -> int | None:
        return self._heap[0][0] if self._heap else None

    def due(self, t_us: int) -> bool:
        """Whether a packet arrives at or before ``t_us`` (the 500 Hz loop asks every tick)."""
        h = self._heap
        return bool(h) and h[0][0] <= t_us

    def pop_due(self, t_us: int) -> list[Any]:
        out = []
        h = self._heap
        while h and h[0][0] <= t_us:
            out.append(heapq.heappop(h)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)


# -------------------------------------------------------------------- builders

def make_links(link_cfg) -> tuple[LinkDirection, LinkDirection]:
    """``(uplink, downlink)`` from the current ``Config.link`` (fixed latencies only):
    zero jitter, lossless, unlimited rate, each with ``numpy.random.default_rng(0)``.

    Every packet arrives exactly ``t_send_us + latency``, also when the caller
    back-dates a send time (lockstep answers): a pure fixed delay keeps send
    order by itself, so these directions are built with ``in_order=False``
    rather than holding a back-dated packet behind a later one.
    """
    return tuple(LinkDirection(round(ms * 1000), rng=np.random.default_rng(0), in_order=False)
                 for ms in (link_cfg.uplink_latency_ms, link_cfg.downlink_latency_ms))


def make_links_from_params(up: LinkParams, down: LinkParams,
                           seed_seq: np.random.SeedSequence) -> tuple[LinkDirection, LinkDirection]:
    """``(uplink, downlink)``, each with its own stream: ``seed_seq.spawn(2)`` in that order."""
    s_up, s_down = seed_seq.spawn(2)
    return (LinkDirection.from_params(up, np.random.default_rng(s_up)),
            LinkDirection.from_params(down, np.random.default_rng(s_down)))


# --------------------------------------------------------------------- presets

@dataclass(frozen=True)
class RadioPreset:
    """What a named radio sets in a link direction: its air rate, its framing
    overhead per packet and its send-queue limit, and nothing else. Latency,
    jitter, loss, duplication and corruption depend on the installation, not
    the datasheet: they always come from the scenario
    (:func:`vehicle_sil.link_config.link_params` merges a preset in)."""
    rate_bytes_s: float
    overhead_bytes: int
    queue_limit_bytes: int | None     # None: no published limit (unbounded)


PRESETS: dict[str, RadioPreset] = {
    # A 2.4 GHz packet radio at 1 Mbit/s on the air: nRF24L01+ Enhanced
    # ShockBurst at its 1 Mbps air data rate (Nordic nRF24L01+ Product
    # Specification v1.0, section 7.3), 125000 B/s. Framing per air packet:
    # preamble 1 byte + address 5 (3-5, the widest) + packet control field
    # 9 bits + CRC 2 (1-2) = 9.125 bytes, taken as 9. (An air packet carries
    # at most 32 bytes of payload; the model charges the framing once per
    # MAVLink packet.) No queue limit: what queues is the host-side bridge in
    # front of the radio, and no datasheet gives its size.
    "radio-2g4": RadioPreset(rate_bytes_s=125000.0, overhead_bytes=9, queue_limit_bytes=None),
    # A SiK telemetry radio (Si1000: 3DR/HolyBro/RFD class), at the 57.6 kbit/s
    # (7200 B/s) it is named for, taken as the air rate. SiK's defaults
    # (ArduPilot/SiK Firmware/radio/parameters.c): SERIAL_SPEED 57 (57600 baud,
    # 5760 B/s with 8N1 framing) and AIR_SPEED 64 kbit/s, shared by both
    # directions in TDM. Framing per air packet (Firmware/radio/radio.c,
    # radio_configure): preamble 40 bits (5 bytes) + sync word 2 + header 2
    # (the net id) + packet length 1 + CRC-16 2 = 12 bytes. Queue limit 1850
    # bytes: the serial receive buffer (RX_BUFF_MAX in Firmware/radio/serial.c),
    # where data waits for its TDM slot; bytes that do not fit are discarded.
    "telemetry-57k6": RadioPreset(rate_bytes_s=7200.0, overhead_bytes=12, queue_limit_bytes=1850),
}
