"""A sweep worker's flights, forked from a preloaded process (tools/forkstart.py),
fly exactly as the flights ``quadfl fly`` starts with ``python -m``."""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor

import pytest

from tools import forkstart
from tools.flight import FlyError, fly
from tools.flights_unchanged import truth_records

OVER = {"duration": 1.5, "strategy": "fl+issgpr", "seed": 3}


def _pool():
    return ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("fork"), initializer=forkstart.preload)


def _fly_forked(out, over):
    assert forkstart.ready()
    return fly("r3_weave", out, overrides=over, quiet=True, plot=False)


def test_a_forked_flight_is_the_started_one_bit_for_bit(tmp_path):
    fly("r3_weave", tmp_path / "exec", overrides=OVER, quiet=True, plot=False)
    with _pool() as ex:
        ex.submit(_fly_forked, tmp_path / "fork", OVER).result()
    a, b = (truth_records(tmp_path / d / "vehicle.tlog") for d in ("exec", "fork"))
    assert len(a) == len(b) > 700
    assert a == b
    # the flight's figures too (the processes' counters hold wall-clock ones: hellos, heartbeats)
    fa, fb = (json.loads((tmp_path / d / "summary.json").read_text())["figures"] for d in ("exec", "fork"))
    assert fa == fb
    # the forked vehicle found its kernels loaded; the started one loaded them
    ka, kb = (json.loads((tmp_path / d / "vehicle_stats.json").read_text())["kernel_load_s"] for d in ("exec", "fork"))
    assert kb < 0.01 < ka


def test_a_forked_flights_error_is_the_command_lines_one_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("not,a\ntrace\n")               # read by the vehicle's link: its error, in the child
    with _pool() as ex:
        fut = ex.submit(_fly_forked, tmp_path / "bad", {**OVER, "link": {"uplink": {"trace": str(bad)}}})
        with pytest.raises(FlyError) as e:
            fut.result()
    assert str(e.value).startswith("the vehicle process did not start: vehicle-sil: ")
    assert "bad.csv:1: link trace: header must be" in str(e.value)
    assert "Traceback" not in "\n".join(getattr(e.value, "stderr_tail", []))


def _stop_forked_vehicle(out):
    """Start a forked vehicle that waits for a ground which never comes; SIGINT it."""
    p = forkstart.start([sys.executable, "-m", "vehicle_sil.cli", "run", "--config", "hover", "--port", "0",
                         "--out", str(out / "v.tlog"), "--stats", str(out / "v.json"), "--duration", "1"],
                        dict(os.environ))
    line = p.stdout.readline()              # it says its port once it is listening
    assert os.getpgid(p.pid) == p.pid       # its own process group, as process_group=0
    p.send_signal(signal.SIGINT)
    try:
        rc = p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        raise
    return line, rc, p.stderr.read()


def test_a_forked_child_says_where_it_listens_and_stops_on_sigint_as_the_command_line(tmp_path):
    with _pool() as ex:
        line, rc, err = ex.submit(_stop_forked_vehicle, tmp_path).result()
    assert line.startswith("vehicle-sil: listening on udp 127.0.0.1:")
    assert rc == 130
    assert "interrupted" in err and "Traceback" not in err
    assert (tmp_path / "v.tlog").is_file()


def test_start_needs_a_preload_and_a_node_module():
    if not forkstart.ready():
        with pytest.raises(RuntimeError):
            forkstart.start([sys.executable, "-m", "offboard.cli"], {})


def _freeze_count() -> int:
    import gc
    return gc.get_freeze_count()


def test_a_preloaded_worker_has_frozen_what_its_flights_inherit():
    """Each forked node collects at its start (the nodes' run); with the preload frozen,
    that walks only what the child made, not the worker's imports and kernels."""
    with _pool() as ex:
        assert ex.submit(_freeze_count).result() > 10_000
