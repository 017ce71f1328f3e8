"""One flight: the two processes started on free UDP ports of 127.0.0.1 (or,
``transport="serial"``, on the two ends of a relayed pseudo-terminal pair,
tools/ptyrelay.py, at a baud the serial transport paces), flown to the end, stopped, and the run folder written (``config.yaml``, both
tlogs, both stats, ``summary.json``, ``flight.png``). ``quadfl fly``, the
experiments and the benchmarks all fly through :func:`fly`."""
from __future__ import annotations

import json
import os
import queue
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from configs.schema import ConfigError, config_hash, dump_yaml, load_config, resolve_duration
from tools import forkstart
from tools.cli import interrupt_raised
from tools.forkstart import arm_death_signal
from tools.provenance import commit, versions
from tools.report import load_vehicle_log, plot_flight, strategy_text, summarize


INTERRUPTED = (": interrupted", ": interrupted; logs are complete")


class FlyError(RuntimeError):
    pass


def _supervise(veh: subprocess.Popen, gnd: subprocess.Popen, backstop_s: float) -> tuple[int, int]:
    """Wait for both processes of a flight; their exit codes.

    Liveness, not wall-clock timeouts, decides (the vehicle was started
    ``--supervised``): a slow or starved pair is waited for. A ground that dies
    with an error ends the vehicle (SIGINT: it closes its logs), which would
    otherwise wait for a hello that cannot come. Once the vehicle has ended,
    the ground sees its socket close and ends too; ``backstop_s`` of wall time
    after that, it is killed (a guard against a hang, not a timeout)."""
    done: queue.Queue = queue.Queue()
    for name, p in (("vehicle", veh), ("ground", gnd)):
        threading.Thread(target=lambda n=name, q=p: (q.wait(), done.put(n)), daemon=True).start()
    first = done.get()
    if first == "ground" and gnd.returncode != 0 and veh.poll() is None:
        veh.send_signal(signal.SIGINT)
    rv = veh.wait()
    try:
        rg = gnd.wait(timeout=backstop_s)
    except subprocess.TimeoutExpired:
        gnd.kill()
        rg = gnd.wait()
    return rv, rg


def _forward(stream, prefix_filter, sink, lines: list) -> None:
    for line in iter(stream.readline, ""):
        lines.append(line.rstrip("\n"))
        if prefix_filter(line):
            sink.write(line)
            sink.flush()
    stream.close()


def fly(scenario: str, out: Path, clock: str = "lockstep", overrides: dict | None = None,
        speed: float | None = None, gcs: str | None = None, quiet: bool = False,
        plot: bool = True, overwrite: bool = False, allow_infeasible: bool = False,
        transport: str = "udp", baud: int = 921600) -> dict:
    """Fly one scenario with both processes; return the summary (also written).
    ``out`` must be new or empty (:func:`prepare_out`): a run folder holds one run.
    A trajectory that breaks the flight envelope is refused before either
    process starts (:func:`preflight`), unless ``allow_infeasible``."""
    cfg = with_duration(load_config(scenario, overrides))
    if not allow_infeasible:
        preflight(cfg, scenario)
    if interrupt_raised():
        raise KeyboardInterrupt     # a Ctrl-C that a library's import swallowed: fly nothing
    prepare_out(out, overwrite)
    cfg_path = out / "config.yaml"
    cfg_path.write_text(dump_yaml(cfg))
    env = dict(os.environ)
    py = sys.executable
    relay = None
    if transport == "serial":
        from tools.ptyrelay import PtyRelay
        relay = PtyRelay().start()      # a null-modem cable: the vehicle on one end, the ground on the other
        vlink = ["--link", f"serial:{relay.paths[0]}:{baud}"]
        glink = f"serial:{relay.paths[1]}:{baud}"
    elif transport == "udp":
        vlink = ["--port", "0"]
        glink = None                    # the port the vehicle prints
    else:
        raise FlyError(f"--transport must be udp or serial, got '{transport}'")
    vcmd = [py, "-m", "vehicle_sil.cli", "run", "--config", str(cfg_path), *vlink,
            "--out", str(out / "vehicle.tlog"), "--clock", clock,
            "--stats", str(out / "vehicle_stats.json")]
    if not quiet:
        vcmd.append("--progress")
    if gcs is not None and speed is None and clock == "lockstep":
        speed = 1.0                 # a person at a ground station: time as they know it
    if speed is not None:
        vcmd += ["--speed", str(speed)]
    mocap_port = None
    if cfg.sensors.pose_path == "mocap":
        # the ground's pose socket, named to both before either starts (a free port, closed
        # and passed on: the small race MAVLINK.md notes)
        mocap_port = free_udp_port()
        vcmd += ["--mocap", f"udpout:127.0.0.1:{mocap_port}"]
    vcmd.append("--supervised")                 # we watch the ground's process: see below
    # The children run in their own process group: a terminal's Ctrl-C reaches this front
    # end only, which passes it on (_stop_children) once it has stopped showing what they
    # print. Had they got it too, one still starting up could print Python's traceback
    # before this process had taken its own interrupt (seen on CI). Their own 'interrupted'
    # lines would repeat the one line this front end says, so they are never shown.
    stopping = threading.Event()
    show = (lambda line: False) if quiet else \
        (lambda line: not stopping.is_set() and not line.rstrip().endswith(INTERRUPTED))
    backstop = cfg.vehicle_process.peer_alive_backstop_s
    children: list[subprocess.Popen] = []
    wall0 = time.perf_counter()
    try:
        return _fly_children(cfg, cfg_path, out, clock, vcmd, env, show, backstop, children, plot, glink,
                             mocap_port, gcs)
    except BaseException as e:
        stopping.set()
        _stop_children(children, backstop)
        if gcs is not None and isinstance(e, KeyboardInterrupt) and _stopped_whole(out):
            # a ground-station session runs until stopped: Ctrl-C is its end, and the
            # run it leaves is as complete as a flight's (the caller shows e.summary)
            e.summary = finish_run(out, cfg, clock, time.perf_counter() - wall0, plot=plot)
        raise
    finally:
        if relay is not None:
            relay.close()


def _stopped_whole(out: Path) -> bool:
    """Both processes stopped and left their stats (the nodes write them on SIGINT)."""
    return all((out / f).is_file() for f in ("vehicle_stats.json", "offboard_stats.json",
                                             "vehicle.tlog", "offboard.tlog"))


def free_udp_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


STOP_GRACE_S = 10.0     # s of wall time a flight's process has to end after the first SIGINT
STOP_REPEAT_S = 2.0     # then s between the SIGINTs repeated to one that has not


def _stop_children(children: list[subprocess.Popen], backstop_s: float) -> None:
    """A Ctrl-C or an error of this front end: SIGINT to the flight's processes
    still running (each closes its logs), then wait for them; one still
    running ``STOP_GRACE_S`` later gets SIGINT again every ``STOP_REPEAT_S``;
    ``backstop_s`` of wall time after the first, kill what is left (a guard
    against a hang).

    Why repeat: a library can swallow an interrupt. One that lands in a C
    extension's init mid-import comes out as ``ImportError`` (scipy's, under
    numba's BLAS check while the vehicle loads its kernels); the library's
    fallback goes on, and the vehicle then waited for a ground that was
    already stopping (seen on CI: a Ctrl-C of ``quadfl fly`` that hung). The
    next interrupt lands in our own wait and ends the process. Why only after
    a grace: a process closing its logs takes milliseconds, and a second
    interrupt then would cut that short."""
    t0 = time.monotonic()
    for p in children:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    kill_at, again_at = t0 + backstop_s, t0 + STOP_GRACE_S
    for p in children:
        while p.poll() is None:
            now = time.monotonic()
            if now >= kill_at:
                p.kill()
                p.wait()
                break
            if now >= again_at:
                p.send_signal(signal.SIGINT)
                again_at = now + STOP_REPEAT_S
            try:
                p.wait(timeout=min(again_at, kill_at) - now)
            except subprocess.TimeoutExpired:
                pass


def _start_child(cmd: list[str], env: dict, show, children: list[subprocess.Popen]):
    """One of a flight's two processes, in its own process group, killed with this
    one (:func:`tools.forkstart.die_with_parent`); its stderr shown through ``show`` and kept.
    Returns the process, its stderr lines so far and the thread reading them."""
    if forkstart.ready():           # a sweep's pool worker: forked, its imports and kernels loaded
        p = forkstart.start(cmd, env, children)
    else:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                             process_group=0, preexec_fn=arm_death_signal())
        children.append(p)
    err: list[str] = []
    t = threading.Thread(target=_forward, args=(p.stderr, show, sys.stderr, err), daemon=True)
    t.start()
    return p, err, t


def _fly_children(cfg, cfg_path: Path, out: Path, clock: str, vcmd: list[str], env: dict, show, backstop: float,
                  children: list[subprocess.Popen], plot: bool, glink: str | None = None,
                  mocap_port: int | None = None, gcs: str | None = None) -> dict:
    py = sys.executable
    wall0 = time.perf_counter()
    veh, v_err, te = _start_child(vcmd, env, show, children)
    # the vehicle prints the port it bound (it asked the OS for a free one), or the serial
    # line it opened; a slow start is waited for as long as the process lives (up to the
    # backstop), a dead one is not
    port = None
    t_end = time.monotonic() + backstop
    while port is None and veh.poll() is None and time.monotonic() < t_end:
        r, _, _ = select.select([veh.stdout], [], [], 0.5)
        if r:
            line = veh.stdout.readline()
            if not line:
                break
            if "listening on udp" in line:
                port = int(line.rsplit(":", 1)[1])
            elif "listening on serial" in line:
                port = 0
    if port is None:
        veh.kill()
        veh.wait()
        te.join(timeout=2)
        raise FlyError("the vehicle process did not start" + (f": {v_err[-1]}" if v_err else ""))
    tv = threading.Thread(target=_forward, args=(veh.stdout, show, sys.stdout, []), daemon=True)
    tv.start()
    gcmd = [py, "-m", "offboard.cli", "run", "--config", str(cfg_path), "--vehicle",
            glink or f"udpout:127.0.0.1:{port}", "--out", str(out / "offboard.tlog"),
            "--stats", str(out / "offboard_stats.json")] + (["--timesync"] if clock == "realtime" else []) \
        + ([] if mocap_port is None else ["--pose-source", f"udpin:127.0.0.1:{mocap_port}"]) \
        + ([] if gcs is None else ["--gcs", gcs])
    gnd, g_err, tg = _start_child(gcmd, env, show, children)
    rv, rg = _supervise(veh, gnd, backstop)     # a Ctrl-C here: fly() stops both
    for t in (te, tv, tg):
        t.join(timeout=5)
    wall = time.perf_counter() - wall0
    if rv != 0 or rg != 0:
        lines = [l for l in v_err + g_err if l.startswith(("vehicle-sil:", "offboard:"))]
        e = FlyError(f"the flight failed (vehicle exit {rv}, ground exit {rg})" + (f": {lines[-1]}" if lines else ""))
        e.stderr_tail = (v_err + g_err)[-12:]
        raise e
    return finish_run(out, cfg, clock, wall, plot=plot)


def copy_inputs(out: Path, cfg) -> list[dict]:
    """Copy each input file the run used (the trajectory's file, link traces:
    ``configs.schema.input_files``) into the run folder as ``KEY.EXT``
    (``trajectory.file.csv``), so that the folder replays anywhere; one entry
    per file for ``summary.json``: the key, the path the run read, the copy's
    name and its sha256."""
    import hashlib

    from configs.schema import input_files

    entries = []
    for key, path in input_files(cfg):
        src = Path(path)
        entry = {"key": key, "path": str(src), "copied_as": None, "sha256": None}
        if src.is_file():
            name = key + src.suffix.lower()
            shutil.copyfile(src, out / name)
            entry["copied_as"] = name
            entry["sha256"] = hashlib.sha256((out / name).read_bytes()).hexdigest()
        entries.append(entry)
    return entries


def finish_run(out: Path, cfg, clock: str, wall_s: float, plot: bool = True) -> dict:
    inputs = copy_inputs(out, cfg)
    vstats = json.loads((out / "vehicle_stats.json").read_text())
    gstats = json.loads((out / "offboard_stats.json").read_text())
    vlog = load_vehicle_log(out / "vehicle.tlog")
    ref = _reference(vlog, cfg)
    figures = summarize(out, cfg, vstats, gstats, vlog=vlog, ref=ref)
    st = figures["strategy"]
    summary = {
        "figures": figures,
        "run": {"clock": clock, "seed": cfg.seed, "config_hash": f"{config_hash(cfg):016x}",
                "plant": cfg.plant, "controller": cfg.controller, "strategy": st["strategy"],
                "compensation": cfg.compensation, "disturbance_dynamics": st["disturbance_dynamics"],
                "speed_sim_per_wall": vstats.get("speed"), "wall_s_total": wall_s,
                "inputs": inputs, "vehicle": vstats, "ground": gstats},
        "provenance": {"commit": commit(), **versions()},
    }
    (out / "summary.json.tmp").write_text(json.dumps(summary, indent=2))
    os.replace(out / "summary.json.tmp", out / "summary.json")   # atomic: complete means complete
    if plot:
        plot_flight(out, out / "flight.png", title=flight_title(out, clock, cfg.seed), cfg=cfg,
                    vlog=vlog, figs=figures, ref=ref)
    return summary


def draw_flight_png(out: Path) -> Path:
    """A complete run folder's ``flight.png``, drawn as its flight would have
    drawn it (the same title and panels), from its logs, ``config.yaml`` and
    ``summary.json``."""
    s = json.loads((out / "summary.json").read_text())
    cfg = load_config(out / "config.yaml")
    vlog = load_vehicle_log(out / "vehicle.tlog")
    png = out / "flight.png"
    plot_flight(out, png, title=flight_title(out, s["run"]["clock"], cfg.seed), cfg=cfg, vlog=vlog,
                figs=s["figures"], ref=_reference(vlog, cfg))
    return png


def flight_title(out: Path, clock: str, seed) -> str:
    """``flight.png``'s title as a flight writes it."""
    return f"{out.name}: {clock}, seed {seed}"


def _reference(vlog, cfg):
    """The reference at the truth's times (``tools.report.reference_at``), for
    the summary and the figure to share; None for a step, which has none."""
    if cfg.trajectory.kind in ("step", "side_steps"):
        return None
    from tools.report import reference_at
    return reference_at(vlog.truth.t, cfg.trajectory)


def _ms(x) -> str:
    return f"{x * 1000:.1f} mm"


def _s(x) -> str:
    return f"{x:.2f} s" if x is not None else "never"


_CAUSES = {"random": "at random", "burst": "in bursts", "trace": "by the trace", "blackout": "in blackouts",
           "queue": "to a full send queue"}


def _link_line(link: dict) -> str:
    """``link: uplink lost 162 of 555 (29.2 %: burst 162), ...`` or that nothing went wrong."""
    parts = []
    for d in ("uplink", "downlink"):
        x = link.get(d)
        if not x:
            continue
        bits = []
        if x["lost"]:
            causes = ", ".join(f"{v} {_CAUSES.get(k, k)}" for k, v in x["lost_by_cause"].items())
            bits.append(f"lost {x['lost']} of {x['sent']} ({x['lost_pct']:.1f} %: {causes})")
        for key, what in (("duplicated", "duplicated"), ("corrupted", "corrupted"),
                          ("commands_too_old", "commands too late (older than command_hold_s)"),
                          ("commands_overtaken", "commands behind a newer one"),
                          ("poses_overtaken", "poses behind a newer one")):
            if x.get(key):
                bits.append(f"{x[key]} {what}")
        if bits:
            parts.append(f"{d} " + ", ".join(bits))
    bo = link.get("blackouts", {})
    for d in ("uplink", "downlink"):
        for a, b in bo.get(d, []):
            parts.append(f"{d} blackout {a:.2f}-{b:.2f} s")
    if not parts:
        return "  link: no packet lost, duplicated, corrupted or late"
    return "  link: " + "; ".join(parts)


def print_summary(out: Path, s: dict) -> None:
    f = s["figures"]
    r = s["run"]
    st = f.get("strategy")
    what = strategy_text(st) if st else f"{r['controller']} on the {r['plant']} plant"
    print(f"\nflight: {what}, {r['clock']}, seed {r['seed']}, "
          f"{f['flown_s']:.2f} s simulated at {r['speed_sim_per_wall'] or 0:.1f}x real time")
    if "step" in f:
        sp = f["step"]
        if sp.get("overshoot_m", 0) is None:
            print("  step response: none, the flight ended before the step")
        else:
            print(f"  step response: overshoot {sp.get('overshoot_m', 0):.3f} m "
                  f"({sp.get('overshoot_pct', 0):.1f} %), "
                  f"rise (10-90 %) {_s(sp.get('rise_s'))}, 95 % at {_s(sp.get('t95_s'))}, "
                  f"settled (2 %) at {_s(sp.get('settling_s'))} after the step")
        print(f"  straight line: max cross-track {_ms(sp.get('max_cross_track_m', 0))}, "
              f"max vertical {_ms(sp.get('max_vertical_dev_m', 0))}")
        print(f"  at the end: position error {_ms(sp['final_position_error_m'])}, "
              f"yaw error {sp['final_yaw_error_rad']:.4f} rad")
    if "side_steps" in f:
        ss = f["side_steps"]
        print(f"  {len(ss['steps'])} side steps: max altitude error {_ms(ss['max_alt_err_m'])} "
              f"(rms {_ms(ss['rms_alt_err_m'])}), max overshoot {ss['max_overshoot_m']:.3f} m, "
              f"max cross-track {_ms(ss['max_cross_track_m'])}, median settling (2 %) "
              f"{_s(ss['median_settling_s'])}, {ss['unsettled_steps']} unsettled")
    if "hover" in f:
        h = f["hover"]
        print(f"  hover: max error {h['max_position_error_m'] * 1000:.2f} mm, "
              f"rms {h['rms_position_error_m'] * 1000:.2f} mm")
    if f.get("moving_mean_error_m") is not None:
        per = ", ".join(f"{c * 1000:.1f}" for c in f["moving_mean_error_per_whole_segment_m"])
        print(f"  after the opening hover: mean error {f['moving_mean_error_m'] * 1000:.1f} mm; "
              f"per whole segment (the weave's circuits, the legs): {per} mm")
    if "yaw_in_place" in f and f["yaw_in_place"]["mean_speed_m_s"] is not None:
        y = f["yaw_in_place"]
        print(f"  yaw in place: mean speed {y['mean_speed_m_s'] * 1000:.1f} mm/s and mean distance from "
              f"the point {_ms(y['mean_position_error_m'])} while turning")
    own = ("step", "side_steps", "hover", "yaw_in_place")                 # kinds with their own line
    if not any(k in f for k in own) and "rms_position_error_m" in f:
        print(f"  tracking: rms error {f['rms_position_error_m'] * 1000:.1f} mm, "
              f"max {f['max_position_error_m'] * 1000:.1f} mm, max yaw error {f['max_yaw_error_rad']:.4f} rad; "
              f"at the end {f['final_position_error_m'] * 1000:.1f} mm from the reference, "
              f"{f['final_speed_m_s'] * 1000:.1f} mm/s")
        per = ", ".join(f"{sg['name']} {sg['max_position_error_m'] * 1000:.1f}"
                        for sg in f.get("segments", []))
        if per:
            print(f"  max error per segment (mm): {per}")
    a, th = f.get("attitude"), f.get("thrust")
    if a and th:
        print(f"  attitude: max tilt {a['max_tilt_deg']:.1f} deg at {a['t_max_tilt_s']:.2f} s "
              f"(tilt_max_deg {a['tilt_max_deg']:g}), max body rate {a['max_body_rate_rad_s']:.2f} rad/s "
              f"at {a['t_max_body_rate_s']:.2f} s; thrust {th['min_m_s2']:.2f} to {th['max_m_s2']:.2f} m/s^2 "
              f"(u_min guard {th['u_min_guard_m_s2']:g}, u_max {th['u_max_m_s2']:g})")
    for a0, b0, why in f.get("guards", {}).get("failsafe", {}).get("intervals", []):
        end = "to the end" if b0 >= f["flown_s"] else f"back to FLY at {b0:.3f} s"
        print(f"  failsafe at {a0:.3f} s ({why}), {end}: {b0 - a0:.2f} s")
    if "link" in f:
        print(_link_line(f["link"]))
    lat = r["vehicle"].get("tick_lateness_us")
    if lat:
        print(f"  realtime loop: tick lateness median {lat['median']:.0f} us, p99 {lat['p99']:.0f} us, "
              f"max {lat['max']:.0f} us, {r['vehicle']['counters']['late_ticks']} late ticks")
    if f.get("warning"):
        print(f"  {f['warning']}")
    names = [f for f in RUN_FILES if (out / f).exists()]
    names += sorted(p.name for p in out.iterdir() if p.is_file() and p.name not in RUN_FILES)   # copied inputs
    print(f"files: {out}/ ({', '.join(names)})")


PREFLIGHT_DT_S = 0.01        # s, sampling of the pre-flight envelope check (quadfl traj check: 2 ms)


def with_duration(cfg):
    """``cfg`` with ``duration: auto`` resolved (configs.schema.resolve_duration:
    the trajectory's end plus ``settle_s``), as the run's config.yaml records
    it; a number is kept. A trajectory that cannot be built, or never ends,
    is a ConfigError in one line."""
    if cfg.duration != "auto":
        return cfg
    from offboard.kinds import make_trajectory
    try:
        traj = make_trajectory(cfg.trajectory)
    except ValueError as e:
        raise ConfigError(f"trajectory: {e}") from None
    return resolve_duration(cfg, traj.duration)


def preflight(cfg, scenario: str = "") -> None:
    """The flight envelope, checked before take-off (tools/envelope.py): a
    trajectory whose flat outputs break a planning limit is refused with one
    line naming the quantity, its peak, the limit, the time and the segment.
    Steps and side steps jump by design and are exempt."""
    from offboard.kinds import make_trajectory
    from tools.envelope import check

    try:
        traj = make_trajectory(cfg.trajectory)
    except ValueError as e:
        raise FlyError(f"trajectory: {e}") from None
    if not traj.continuous or cfg.trajectory.kind == "commanded":
        return      # nothing planned ahead: each commanded motion is planned within gcs.max_speed_m_s, max_accel_m_s2
    env = check(traj, cfg, dt=PREFLIGHT_DT_S)
    if not env.ok:
        raise FlyError(f"the trajectory breaks the flight envelope: {env.error_line()} "
                       f"(quadfl traj check {scenario or 'SCENARIO'} shows it all; --allow-infeasible flies it anyway)")


RUN_FILES = ("config.yaml", "summary.json", "vehicle.tlog", "offboard.tlog", "vehicle_stats.json",
             "offboard_stats.json", "flight.png")


def prepare_out(out: Path, overwrite: bool = False) -> None:
    """Make ``out`` ready for one run: created if new; an empty folder is used
    as it is; a non-empty one is refused (its files would mix with the new
    run's), unless ``overwrite``, which empties it first, and only if it looks
    like one of ours (it holds a run's or an experiment's files), so a
    mistyped ``--out ~`` empties nothing."""
    if out.exists() and not out.is_dir():
        raise FlyError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise FlyError(f"--out {out}: the folder is not empty (another run's files); "
                           f"pick a new folder, or pass --overwrite to empty it first")
        ours = any((out / f).exists() for f in RUN_FILES) or any(out.glob("*/config.yaml")) \
            or any(out.glob("*/*/config.yaml"))
        if not ours:
            raise FlyError(f"--out {out}: --overwrite empties only a run or experiment folder, "
                           f"and this one holds none of a run's files")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)


def default_out(name: str) -> Path:
    """A new folder ``runs/<name>-<time>`` of its own, created exclusively: two
    flights started in the same second get ``...-HHMMSS`` and ``...-HHMMSS-2``."""
    stem = Path(name).stem
    base = Path("runs") / f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    base.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10000):
        p = base if k == 1 else base.with_name(f"{base.name}-{k}")
        try:
            p.mkdir()
            return p
        except FileExistsError:
            continue
    raise FlyError(f"cannot make a new run folder beside {base}: 10000 already exist")
