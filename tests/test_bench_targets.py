"""``python -m tools.bench_targets --quick``: the machinery of issue 15's
benchmark runs and prints every figure beside its target (the speed itself
is never asserted: it depends on the machine)."""
import json
import subprocess
import sys
from pathlib import Path

from tools.bench_targets import TARGETS

ROOT = Path(__file__).resolve().parents[1]


def test_quick_prints_every_target_with_a_figure(tmp_path):
    out = tmp_path / "t.json"
    r = subprocess.run([sys.executable, "-m", "tools.bench_targets", "--quick", "--json", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(out.read_text())
    for key, label, target, unit, _ in TARGETS:
        m = res["median"][key]
        assert m is not None and m > 0, (key, res["values"][key])
        line = next(l for l in r.stdout.splitlines() if l.strip().startswith(label))
        assert f"{target:g}{unit}" in line and ("met" in line), line
    lat = res["realtime_tick_lateness_us"]
    assert lat["median"] is not None and lat["p99"] >= lat["median"]
