"""The land detector (vehicle_sil/land_detector.py), PX4's stages: synthetic
state sequences, and closed loops of plant, law and onboard stack (no
sockets): a failsafe descent and a landing reference onto the floor, ending
landed and disarmed."""
import math

import pytest

from configs.schema import load_config
from vehicle_sil.dynamics import make_plant
from vehicle_sil.land_detector import (AIR, GROUND_CONTACT, LANDED, MAYBE_LANDED, LandDetector, land_params,
                                       stage)
from vehicle_sil.law import law_params
from vehicle_sil.onboard import ARMED, DISARMED, FAILSAFE, FLY, LAND, TAKEOFF, FailsafeGains, Onboard, life_params

G = 9.81
TICK = 2000
L = land_params(load_config("hover").lifecycle, G)
STILL = (0.0, 0.0, 0.0)


def test_px4_defaults_mirrored():
    assert L.vz_max == 0.25 and L.trigger_us == 1_000_000
    assert L.rot_max == pytest.approx(math.radians(20.0))
    assert L.u_low == pytest.approx(3.0 + 0.3 * (G - 3.0))


@pytest.mark.parametrize("contact,vz,u,w,want", [
    (False, 0.0, 0.0, STILL, AIR),                 # no contact
    (True, -0.3, 0.0, STILL, AIR),                 # still sinking
    (True, 0.3, 0.0, STILL, AIR),                  # rising
    (True, 0.0, 9.0, STILL, GROUND_CONTACT),       # thrust high
    (True, 0.0, 3.0, (0.0, 0.4, 0.0), GROUND_CONTACT),  # turning (23 deg/s)
    (True, 0.1, 5.0, STILL, MAYBE_LANDED),
])
def test_each_condition_is_needed(contact, vz, u, w, want):
    assert stage(contact, vz, u, w, L) == want


def test_landed_after_the_trigger_time_held_without_a_break():
    d = LandDetector(L)
    t = 0
    for _ in range(499):                                  # 0.998 s of maybe landed
        assert d.update(t, True, 0.0, 3.0, STILL) == MAYBE_LANDED
        t += TICK
    d.update(t, True, 0.0, 9.0, STILL)                    # one period of high thrust: the wait restarts
    t += TICK
    seen = []
    for k in range(501):                                  # 1 s after the first: landed
        seen.append(d.update(t, True, 0.0, 3.0, STILL))
        t += TICK
    assert seen[:-1] == [MAYBE_LANDED] * 500 and seen[-1] == LANDED and d.detections == 1
    assert d.update(t, False, 1.0, 20.0, STILL) == LANDED        # stays landed until reset
    d.reset()
    assert d.update(t, False, 1.0, 20.0, STILL) == AIR


# ------------------------------------------------------------ closed loop ---

def _rise(t, t0, z0, z1, T):
    """A rest-to-rest rise from z0 to z1 over T from t0, degree 9 (continuous
    through snap): (z, v, a, j, s)."""
    s = min(max((t - t0) / T, 0.0), 1.0)
    c, e = (126, -420, 540, -315, 70), (5, 6, 7, 8, 9)
    out = []
    for d in range(5):
        v = 0.0
        for ci, ei in zip(c, e):
            k = ci
            for j in range(d):
                k *= ei - j
            v += k * s ** (ei - d)
        out.append(z0 + (z1 - z0) * v if d == 0 else (z1 - z0) * v / T ** d)
    return out


class Loop:
    """Plant, onboard stack and an exact-state ground (eq. ``swff``'s s_ff of a
    vertical reference) at 500 Hz, the ground answering every 5th tick."""

    def __init__(self, plant="ideal", start="landed", z0=1.0):
        self.cfg = cfg = load_config("hover", {"plant": plant, "floor": {"enabled": True},
                                               "lifecycle": {"start": start},
                                               "trajectory": {"start": [0.0, 0.0, z0, 0.0]}})
        c = cfg.control
        self.P = law_params(c, 1.0 / c.law_rate_hz)
        vp = cfg.vehicle_process
        self.pl = make_plant(cfg)
        self.ob = Onboard(self.P, int(vp.command_hold_s * 1e6),
                          FailsafeGains(vp.failsafe_speed_gain, vp.failsafe_accel_max, vp.failsafe_descent_rate),
                          0.0, (1.0, 0.0, 0.0, 0.0), life=life_params(cfg))
        self.k = 0
        z_hold = self.pl.p_w[2]
        self.ref = lambda t: (z_hold, 0.0, 0.0, 0.0, 0.0)
        self.ground = True
        self.modes = []
        self.u_log = []

    def run(self, seconds):
        c = self.cfg.control
        pl, ob = self.pl, self.ob
        for _ in range(int(round(seconds * 500))):
            t_us = self.k * TICK
            t = t_us * 1e-6
            if self.ground and self.k % 5 == 0:
                z, vz, az, jz, sz = self.ref(t)
                p, v = pl.p_w, pl.v_w
                s_ff = (-c.k1[0] * p[0] - c.k2[0] * v[0], -c.k1[1] * p[1] - c.k2[1] * v[1],
                        -c.k1[2] * (p[2] - z) - c.k2[2] * (v[2] - vz) + c.k3 * az + c.k4 * jz + sz)
                ob.offer_snap(t_us, t_us, s_ff, (0.0, 0.0, 0.0))
            m = ob.mode
            u, a = ob.control(t_us, pl.R_wb, pl.omega_b, None, pl, None)
            if ob.mode != m:
                self.modes.append((t, ob.mode, ob.why))
            self.u_log.append(u)
            pl.step(self.P.dt, u, a)
            self.k += 1
        return self

    @property
    def t_us(self):
        return self.k * TICK


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_a_failsafe_descent_lands_and_disarms_on_the_floor(plant):
    """Air start 1 m up, the ground lost at 0.5 s: failsafe, descent at 0.5 m/s,
    on the floor the thrust goes down to idle, landed after the trigger time,
    and at once disarmed, rotors stopped (the link is lost: on the floor that
    means disarmed, without COM_DISARM_LAND's wait); and it stays disarmed."""
    lp = Loop(plant, "air", 1.0).run(0.5)
    assert lp.ob.mode == FLY
    lp.ground = False
    lp.ob.ground_lost("ground lost")
    assert lp.ob.mode == FAILSAFE
    lp.run(9.0)
    modes = [m for _, m, _ in lp.modes]
    assert modes == [ARMED, DISARMED]
    t_armed = next(t for t, m, _ in lp.modes if m == ARMED)
    t_dis = next(t for t, m, _ in lp.modes if m == DISARMED)
    assert t_dis - t_armed == pytest.approx(0.002)
    assert 2.0 < t_armed < 5.0                                     # 1 m at 0.5 m/s, then the thrust down, 1 s wait
    assert "on the floor, disarmed" in lp.ob.why
    assert lp.pl.in_contact and lp.u_log[-1] == 0.0
    assert lp.ob.counters()["landings_detected"] == 1 and lp.ob.counters()["link_loss_disarms"] == 1
    assert lp.ob.arm(lp.t_us)[0] is False                          # link lost: stays disarmed


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_landed_start_arm_take_off_fly_land_and_auto_disarm(plant):
    """The whole life cycle: landed and disarmed, armed (spool-up, smooth),
    take-off from (u_idle, 0) under a reference rising 1 m, continuous through
    snap, flown, landed by a reference down to the floor, landed, disarmed."""
    lp = Loop(plant, "landed").run(0.5)
    z_rest = lp.pl.p_w[2]
    assert lp.ob.mode == DISARMED and max(lp.u_log) == 0.0
    assert lp.ob.arm(lp.t_us) == (True, "armed")
    n0 = len(lp.u_log)
    lp.run(1.5)
    spool = lp.u_log[n0:]
    assert spool[-1] == pytest.approx(3.0) and max(b - a for a, b in zip(spool, spool[1:])) < 0.01  # no jump
    assert lp.ob.takeoff(lp.t_us)[0] and lp.ob.mode == TAKEOFF
    assert abs(lp.ob.thrust.u_dot) < 1e-9                           # the extension starts from (u_idle, 0)
    t0 = lp.t_us * 1e-6 + 0.5
    lp.ref = lambda t: _rise(t, t0, z_rest, 1.0, 2.5)
    n1 = len(lp.u_log)
    lp.run(4.5)
    rise = lp.u_log[n1:]
    assert max(abs(b - a) for a, b in zip(rise, rise[1:])) < 0.1    # the thrust rises smoothly
    assert lp.pl.p_w[2] == pytest.approx(1.0, abs=0.01)
    assert lp.ob.fly(lp.t_us)[0] and lp.ob.mode == FLY
    assert lp.ob.land(lp.t_us)[0] and lp.ob.mode == LAND
    t1 = lp.t_us * 1e-6
    lp.ref = lambda t: _rise(t, t1, 1.0, z_rest - 0.03, 3.0)        # to 3 cm into the floor, as a land plan ends
    lp.run(8.0)
    names = [m for _, m, _ in lp.modes]
    assert names[-2:] == [ARMED, DISARMED], lp.modes
    assert lp.modes[-1][0] - lp.modes[-2][0] == pytest.approx(2.0, abs=0.003)   # COM_DISARM_LAND
    assert lp.ob.why == "landed: disarmed" and lp.ob.counters()["auto_disarms"] == 1
    assert lp.ob.counters()["landings_detected"] == 1
    assert abs(lp.pl.p_w[2] - z_rest) < 0.002 and lp.pl.in_contact
