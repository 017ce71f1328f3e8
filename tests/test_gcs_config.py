"""The gcs: section (configs/defaults.yaml, configs/schema.py): defaults and one-line errors."""
import pytest

from configs.schema import ConfigError, load_config


def test_defaults_mirror_px4():
    g = load_config("hover").gcs
    assert g.offboard_loss_timeout_s == 0.5            # COM_OF_LOSS_T
    assert g.land_speed_m_s == 0.7                     # MPC_LAND_SPEED
    assert (g.mission_retry_s, g.mission_timeout_s) == (0.25, 5.0)
    assert g.geofence.min < g.geofence.max and len(g.origin) == 3


@pytest.mark.parametrize("over, words", [
    ({"gcs": {"geofence": {"min": [3.0, 0.0, 0.0]}}}, ["gcs.geofence.min", "x (3) must be below"]),
    ({"gcs": {"origin": [95.0, 0.0, 0.0]}}, ["gcs.origin", "latitude"]),
    ({"gcs": {"origin": [1.0, 2.0]}}, ["gcs.origin", "3 numbers"]),
    ({"gcs": {"takeoff_alt_m": float("nan")}}, ["gcs.takeoff_alt_m", "finite"]),
    ({"gcs": {"mission_retry_s": 6.0}}, ["gcs.mission_retry_s", "below"]),
    ({"gcs": {"mission_max_items": 1.5}}, ["gcs.mission_max_items", "integer"]),
    ({"gcs": {"fence": {}}}, ["unknown config key 'gcs.fence'"]),
])
def test_bad_gcs_values_name_the_key_in_one_line(over, words):
    with pytest.raises(ConfigError) as e:
        load_config("hover", over)
    assert "\n" not in str(e.value)
    for w in words:
        assert w in str(e.value)
