"""The one configuration system: defaults in one file, typed and validated."""
import dataclasses

import pytest
import yaml

from configs.schema import ConfigError, config_hash, dump_yaml, load_config, shared_hash, shipped_scenarios
from tools.cli import parse_set


def test_shipped_scenarios_load():
    assert {"hover", "r1_step"} <= set(shipped_scenarios())
    for name in shipped_scenarios():
        cfg = load_config(name)
        assert dataclasses.is_dataclass(cfg)


def test_r1_step_is_the_papers_step():
    c = load_config("r1_step")
    assert c.trajectory.kind == "step"
    assert c.trajectory.start == (0.0, 0.0, 0.0, 0.0)
    assert c.trajectory.target == (0.0, 3.0, 0.0, 3.1316)
    assert c.trajectory.at == 1.0 and c.duration == 7.0
    assert c.plant == "ideal" and c.ideal.tau is None and c.control.tau_u is None
    assert c.control.k1 == (1040.0, 1040.0, 1900.0) and c.control.k2 == (600.0, 600.0, 1140.0)
    assert c.control.k3 == 190.0 and c.control.k4 == 25.0
    assert (c.control.k_yaw, c.control.k_yaw_rate) == (30.0, 10.0)


def test_config_is_frozen():
    c = load_config("hover")
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.duration = 3.0


def test_resolved_config_reloads_identically(tmp_path):
    c = load_config("r1_step", {"control": {"tau_u": 10.0}, "seed": 7})
    f = tmp_path / "config.yaml"
    f.write_text(dump_yaml(c))
    assert load_config(f) == c
    assert config_hash(load_config(f)) == config_hash(c)


@pytest.mark.parametrize("over, words", [
    ({"nope": 1}, ["unknown config key 'nope'"]),
    ({"control": {"nope": 1}}, ["unknown config key 'control.nope'"]),
    ({"control": 3}, ["control", "mapping"]),
    ({"control": {"k3": 1e9}}, ["control.k3", "out of range"]),
    ({"control": {"k1": [1, 2, 3, 4]}}, ["control.k1", "3 numbers"]),
    ({"control": {"k1": [1, 2, "x"]}}, ["control.k1", "number"]),
    ({"control": {"k4": float("nan")}}, ["control.k4", "finite"]),
    ({"control": {"k4": True}}, ["control.k4", "number"]),
    ({"control": {"k4": None}}, ["control.k4", "null"]),
    ({"duration": -1}, ["duration", "out of range"]),
    ({"seed": 1.5}, ["seed", "integer"]),
    ({"plant": "blimp"}, ["plant", "blimp", "ideal"]),
    ({"trajectory": {"kind": "loop"}}, ["trajectory.kind", "loop"]),
    ({"vehicle": {"yaw_first_desaturation": "yes"}}, ["yaw_first_desaturation", "true or false"]),
    ({"control": {"u_min": 50.0, "u_max": 45.0}}, ["u_min"]),
    ({"control": {"pose_rate_hz": 300.0}}, ["pose_rate_hz", "divide"]),
    ({"plant": "rotors", "vehicle": {"rotor_speed_max": 300.0}}, ["weight"]),
    # each planning limit inside the law's guard of the same name
    ({"planning": {"u_max": 46.0}}, ["planning.u_max", "above its guard control.u_max"]),
    ({"planning": {"tilt_max_deg": 75.0}}, ["planning.tilt_max_deg", "above its guard control.tilt_max_deg"]),
    ({"planning": {"alpha_max": 500.0}}, ["planning.alpha_max", "above its guard control.alpha_max"]),
    ({"planning": {"u_min": 1.5}}, ["planning.u_min", "below its guard control.u_min"]),
    ({"planning": {"u_min": 40.0}}, ["planning.u_min", "below planning.u_max"]),
    ({"control": {"tilt_max_deg": 50.0}}, ["planning.tilt_max_deg", "control.tilt_max_deg = 50"]),
    ({"planning": {"omega_max": -1.0}}, ["planning.omega_max", "out of range"]),
])
def test_bad_values_name_the_key(over, words):
    with pytest.raises(ConfigError) as e:
        load_config("hover", over)
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg


@pytest.mark.parametrize("over, message", [
    ({"trajectory": {"kind": "step", "targt": [0, 0, 0, 0]}},
     "unknown config key 'trajectory.targt' (did you mean 'trajectory.target'?)"),
    ({"contrl": {"k3": 1}}, "unknown config key 'contrl' (did you mean 'control'?)"),
    ({"link": {"uplink": {"los": 0.1}}},
     "unknown config key 'link.uplink.los' (did you mean 'link.uplink.loss'?)"),
    # the right name at the wrong depth
    ({"tau_u": 25}, "unknown config key 'tau_u' (did you mean 'control.tau_u'?)"),
    # list items are checked against their dataclass
    ({"wind": {"fans": [{"positon": [0, 0, 0]}]}},
     "unknown config key 'wind.fans[0].positon' (did you mean 'wind.fans[0].position'?)"),
    # nothing close: no guess
    ({"xyzzy": 1}, "unknown config key 'xyzzy'"),
])
def test_a_misspelled_key_gets_the_closest_real_one(over, message):
    with pytest.raises(ConfigError) as e:
        load_config("hover", over)
    assert str(e.value) == message


def test_a_misspelled_scenario_gets_the_closest_shipped_one():
    with pytest.raises(ConfigError) as e:
        load_config("r1step")
    assert "unknown scenario 'r1step' (did you mean 'r1_step'?)" in str(e.value)
    assert "quadfl scenarios" in str(e.value)


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ConfigError) as e:
        load_config("r9_flip")
    assert "r9_flip" in str(e.value) and "r1_step" in str(e.value)


def test_parse_set():
    assert parse_set(["control.k3=200", "plant=rotors", "control.tau_u=null"]) == \
        {"control": {"k3": 200, "tau_u": None}, "plant": "rotors"}
    with pytest.raises(ConfigError):
        parse_set(["control.k3"])


def test_shared_hash_covers_the_linearization_only():
    base = load_config("hover")
    assert shared_hash(load_config("hover", {"duration": 99.0})) == shared_hash(base)
    assert shared_hash(load_config("hover", {"link": {"uplink_latency_ms": 50}})) == shared_hash(base)
    assert shared_hash(load_config("hover", {"control": {"k3": 191.0}})) != shared_hash(base)
    assert shared_hash(load_config("hover", {"control": {"tau_u": 10.0}})) != shared_hash(base)
    # the planning limits are the ground's alone
    planned = load_config("hover", {"planning": {"tilt_max_deg": 45.0, "u_max": 30.0}})
    assert shared_hash(planned) == shared_hash(base) and config_hash(planned) != config_hash(base)


def test_planning_defaults_keep_a_margin_inside_the_guards():
    """80-90 % of each guard (1.5 x the low-thrust one), as defaults.yaml says."""
    c = load_config("hover")
    p, g = c.planning, c.control
    assert 0.8 <= p.u_max / g.u_max <= 0.9
    assert 0.8 <= p.tilt_max_deg / g.tilt_max_deg <= 0.9
    assert 0.8 <= p.alpha_max / g.alpha_max <= 0.9
    assert p.u_min == 1.5 * g.u_min
    assert p.omega_max == pytest.approx(0.8 * 2000.0 * 3.14159265 / 180.0, rel=0.01)


def test_every_default_has_a_comment():
    """Every leaf of defaults.yaml carries a comment (unit and source) on its line."""
    from configs import DEFAULTS
    data = yaml.safe_load(DEFAULTS.read_text())

    def leaves(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from leaves(v, prefix + k + ".")
            else:
                yield prefix + k, k
    lines = DEFAULTS.read_text().splitlines()
    for full, key in leaves(data):
        line = next(l for l in lines if l.strip().startswith(key + ":"))
        assert "#" in line, f"{full} has no comment"


def test_yaw_in_place_needs_a_yaw_rate():
    with pytest.raises(ConfigError, match="trajectory.yaw_rate_deg_s"):
        load_config("r3_yaw", {"trajectory": {"yaw_rate_deg_s": 0.0}})


def test_each_trajectory_kind_validates_its_own_keys():
    """A key of another kind is an error naming the kind and its keys; a key of
    the kind is typed and ranged by the kind; the resolved config dumps flat
    and loads back to the same."""
    with pytest.raises(ConfigError, match="'trajectory.ramp' is not a key of trajectory kind 'step' "
                                          r"\(its keys: kind, start, target, at\)"):
        load_config("r1_step", {"trajectory": {"ramp": 3.0}})
    with pytest.raises(ConfigError, match="'trajectory.target' is not a key of trajectory kind 'hover'"):
        load_config("hover", {"trajectory": {"target": [1, 0, 0, 0]}})
    with pytest.raises(ConfigError, match="trajectory.count"):
        load_config("r2_side_steps", {"trajectory": {"count": 0}})
    with pytest.raises(ConfigError, match="'trajectory.kind' must be one of .*did you mean 'weave'"):
        load_config("hover", {"trajectory": {"kind": "weav"}})
    c = load_config("r3_weave")
    assert (c.trajectory.kind, c.trajectory.at, c.trajectory.ramp) == ("weave", 1.0, 2.0)
    d = yaml.safe_load(dump_yaml(c))["trajectory"]
    assert d == {"kind": "weave", "start": [0.0, 0.0, 1.5, 0.0], "at": 1.0, "ramp": 2.0}
    with pytest.raises(AttributeError, match="trajectory kind 'weave' has no key 'target'"):
        c.trajectory.target
    # a kind chosen by --set takes that kind's defaults
    s = load_config("hover", {"trajectory": {"kind": "side_steps"}})
    assert (s.trajectory.count, s.trajectory.period) == (1, 4.0)


def test_trajectory_kinds_have_defaults_and_a_class():
    """The config's kinds, the defaults' kinds and the ground's classes are the same set."""
    from configs import DEFAULTS
    from configs.schema import TRAJECTORY_KINDS
    from offboard.kinds import KINDS
    kinds = yaml.safe_load(DEFAULTS.read_text())["trajectory_kinds"]
    assert set(kinds) == set(TRAJECTORY_KINDS) == set(KINDS)


def test_a_config_yaml_from_before_the_kinds_had_their_own_keys_still_loads(tmp_path):
    """Recorded run folders hold every old trajectory key at its default: those
    are dropped on load; a key of another kind at any other value is still an error."""
    old = yaml.safe_load(dump_yaml(load_config("r3_weave")))
    old["trajectory"].update({"target": [0.0, 0.0, 0.0, 0.0], "count": 1, "period": 4.0,
                              "yaw_rate_deg_s": 120.0, "turns": 4.0})
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    assert load_config(tmp_path / "config.yaml") == load_config("r3_weave")
    old["trajectory"]["turns"] = 3.0
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(old))
    with pytest.raises(ConfigError, match="'trajectory.turns' is not a key of trajectory kind 'weave'"):
        load_config(tmp_path / "config.yaml")
