"""The ground-station modules are pure: no socket, clock, thread or pymavlink, however deep
(tests/test_layout.py's walk, applied to them; their own list, so that file stays as it is)."""
import pytest
from test_layout import FORBIDDEN, MODULES, imports_of, pulled_in

GCS_PURE = ["offboard.mav_common", "offboard.px4_modes", "offboard.commands", "offboard.setpoints",
            "offboard.geofence", "offboard.mission", "offboard.params", "offboard.geodesy"]


@pytest.mark.parametrize("mod", GCS_PURE)
def test_gcs_modules_touch_no_socket_clock_or_wire(mod):
    assert mod in MODULES
    for m in sorted(pulled_in(mod)):
        found = {n.split(".")[0] for n in imports_of(MODULES[m], top_level_only=True)} & FORBIDDEN
        assert not found, f"{mod} pulls in {m}, which imports {sorted(found)}"


def test_the_readme_lists_them():
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "offboard" / "README.md").read_text()
    for mod in GCS_PURE:
        assert f"`{mod.split('.')[1]}.py`" in text, mod
