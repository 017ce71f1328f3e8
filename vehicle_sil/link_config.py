"""The scenario's ``link`` section as the emulated link's parameters: the
vehicle-only adapter between :mod:`configs.schema` and :mod:`vehicle_sil.link`,
with the radio presets merged in. No socket, no clock."""
from __future__ import annotations

from configs.schema import Config
from vehicle_sil import seeds
from vehicle_sil.link import PRESETS, LinkDirection, LinkParams, make_links_from_params


def link_params(cfg: Config, direction: str) -> LinkParams:
    """:class:`~vehicle_sil.link.LinkParams` of one direction (``'uplink'`` |
    ``'downlink'``). A ``preset`` names a radio (a
    :class:`~vehicle_sil.link.RadioPreset`) and supplies its air rate, framing
    overhead and queue limit where the scenario leaves those null (rate, queue)
    or zero (overhead); latency, jitter, loss, duplication and corruption
    always come from the scenario. Raises ``ValueError`` naming the direction."""
    d = getattr(cfg.link, direction)
    rate, overhead, queue = d.rate_bytes_s, int(d.overhead_bytes), d.queue_limit_bytes
    if d.preset is not None:
        pr = PRESETS[d.preset]
        rate = pr.rate_bytes_s if rate is None else rate
        overhead = pr.overhead_bytes if overhead == 0 else overhead
        queue = pr.queue_limit_bytes if queue is None else queue
    try:
        return LinkParams(
            latency_ms=getattr(cfg.link, f"{direction}_latency_ms"), jitter_ms=d.jitter_ms,
            jitter_dist=d.jitter_dist if d.jitter_ms > 0 else "none", in_order=d.in_order,
            loss=d.loss, burst_len=d.burst_len, duplicate=d.duplicate, corrupt=d.corrupt,
            rate_bytes_s=rate, overhead_bytes=overhead,
            queue_limit_bytes=None if queue is None else int(queue),
            blackouts=d.blackouts, trace=d.trace)
    except ValueError as e:
        raise ValueError(f"{direction}: {e}") from None


def links_from_config(cfg: Config) -> tuple[LinkDirection, LinkDirection]:
    """``(uplink, downlink)`` of a scenario, drawing on the run's ``link``
    stream (:mod:`vehicle_sil.seeds`). Raises ``ValueError`` (a bad parameter,
    a trace file that cannot be read) with one line."""
    return make_links_from_params(link_params(cfg, "uplink"), link_params(cfg, "downlink"),
                                  seeds.stream(cfg.seed, "link"))
