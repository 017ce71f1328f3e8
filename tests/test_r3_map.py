"""``quadfl experiment r3-map`` (tools/experiments_r3.py ``run_map``): the
regime map's plan, a small map flown through the engine and resumed, and its
table and figure from a summary."""
import json

import numpy as np
import pytest

from tools.experiments_r3 import (HYBRID, MAP_STRATEGIES, map_cells, plot_map, print_map, print_sweep,
                                  run_map, summarize_r3)


def test_the_map_has_every_cell_and_one_without_turbulence():
    cells = map_cells()
    turb = [c for c in cells if c["correlation_time"] is not None]
    assert len(turb) == 15 and len({(c["turbulence"], c["correlation_time"]) for c in turb}) == 15
    none = cells[-1]
    assert none["wind"] == {"turbulence": 0.0, "turbulence_floor": 0.0}
    assert len({c["folder"] for c in cells}) == len(cells)


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map")
    s = run_map(out, [1, 2], 1, {"duration": 2.5}, turbulence=(0.15,), correlation_s=(0.2,))
    return out, s


def test_a_small_map_flies_both_seeds_at_the_default_cell_only(small_map):
    out, s = small_map
    cells = {c["folder"]: c for c in s["cells"]}
    assert set(cells) == {"turb15-T0.2", "no-turbulence"}
    d, n = cells["turb15-T0.2"], cells["no-turbulence"]
    assert d["default"] and d["seeds"] == [1, 2] and not n["default"] and n["seeds"] == [1]
    for c in (d, n):
        for sd in c["seeds"]:
            for st in MAP_STRATEGIES:
                assert (out / c["folder"] / f"seed{sd}" / st / "trial1" / "summary.json").exists()
    assert not (out / "no-turbulence" / "seed2").exists()
    # the cell's flights had the cell's wind
    import yaml
    w = yaml.safe_load((out / "no-turbulence" / "seed1" / HYBRID / "trial1" / "config.yaml").read_text())["wind"]
    assert w["turbulence"] == 0.0 and w["turbulence_floor"] == 0.0
    # the cut is computed from the cell's figures
    m = d["mean_error_m"]
    assert d["cut_hybrid"] == pytest.approx(1 - m[HYBRID] / m["fl+l1"])
    assert d["hybrid_vs_best"] == pytest.approx(m[HYBRID] / min(m["fl+l1"], m["fl+issgpr"]) - 1)
    assert (out / "map.png").stat().st_size > 10000
    assert json.loads((out / "summary.json").read_text())["cells"][0]["folder"] == "turb15-T0.2"


def test_the_same_map_again_flies_nothing(small_map, capsys):
    out, s = small_map
    before = {p: p.stat().st_mtime_ns for p in out.rglob("summary.json") if "trial" in str(p)}
    again = run_map(out, [1, 2], 1, {"duration": 2.5}, turbulence=(0.15,), correlation_s=(0.2,))
    after = {p: p.stat().st_mtime_ns for p in out.rglob("summary.json") if "trial" in str(p)}
    assert before == after and len(before) == 9
    assert again["cells"] == s["cells"]


def _summary():
    turb, cols = [0.05, 0.1, 0.15, 0.2, 0.3], [0.05, 0.2, 0.5]
    cells = []
    for tb in turb:
        for T in cols:
            l1, ml = 0.08 + tb * 0.2, 0.05 + tb * 0.3 + T * 0.01
            cells.append({"turbulence": tb, "correlation_time": T, "default": (tb, T) == (0.15, 0.2),
                          "seeds": [1], "folder": f"turb{tb * 100:g}-T{T:g}",
                          "mean_error_m": {"fl+l1": l1, "fl+issgpr": ml, HYBRID: 0.9 * min(l1, ml)},
                          "cut_issgpr": 1 - ml / l1, "cut_hybrid": 1 - 0.9 * min(l1, ml) / l1,
                          "hybrid_vs_best": -0.1, "best_of_two": "fl+issgpr"})
    cells.append({"turbulence": 0.0, "correlation_time": None, "default": False, "seeds": [1],
                  "folder": "no-turbulence", "mean_error_m": {"fl+l1": 0.07, "fl+issgpr": 0.03, HYBRID: 0.08},
                  "cut_issgpr": 1 - 3 / 7, "cut_hybrid": 1 - 8 / 7, "hybrid_vs_best": 8 / 3 - 1,
                  "best_of_two": "fl+issgpr"})
    return {"experiment": "r3-map", "seeds": [1, 2], "trials": 3, "default": [0.15, 0.2],
            "l1": {"omega_c": 7.0, "residual_omega_c": 7.0}, "score_of": "trials 2 on, converged",
            "turbulence": turb, "correlation_s": cols, "cells": cells}


def test_the_table_names_the_cells_where_the_hybrid_loses(tmp_path, capsys):
    s = _summary()
    print_map(s, tmp_path)
    out = capsys.readouterr().out
    assert "<- default" in out
    assert out.count("worse than the better by > 5 %") == 1
    assert "more than 5 %: 1 of 16" in out
    assert "seeds: the seeds flown in the cell" in out           # every column has its legend line
    png = plot_map(tmp_path, s)
    assert png.stat().st_size > 20000


def test_every_column_of_the_r3_sweep_table_is_explained(tmp_path, capsys):
    fig = {"fl+l1": 0.1, "fl+issgpr": 0.08, HYBRID: 0.07, "reduction_vs_l1": 0.2,
           "hybrid_reduction_vs_l1": 0.3, "hybrid_reduction_vs_issgpr": 0.125, "per_seed": {}}
    print_sweep({"seeds": [1], "trials": 1, "what": "residual-l1", "key": "l1.residual_omega_c",
                 "rows": [{"value": 15.0, "weave": fig, "yaw": fig}]}, tmp_path)
    out = capsys.readouterr().out
    head = next(line for line in out.splitlines() if line.lstrip().startswith("value"))
    legend = out.split(head, 1)[1]
    for col in ("value", "l1", "ml", "hyb", "ml cut", "hyb cut", "hyb/ml"):
        assert f"{col}:" in legend or f"{col} /" in legend or f"/ {col}" in legend, col
    assert "value: the value of l1.residual_omega_c flown" in legend


def test_the_r3_summary_says_whether_the_hybrid_beats_both():
    rows = lambda *e: [{"mean_error_m": x, "per_circuit_m": [x]} for x in e]   # noqa: E731
    res = {"seed1": {"fl+l1": rows(0.1, 0.08, 0.08), "fl+issgpr": rows(0.09, 0.07, 0.07),
                     HYBRID: rows(0.08, 0.05, 0.05)}}
    d = summarize_r3("weave", res, 3)["per_seed"]["seed1"]
    assert d["hybrid_reduction_vs_l1"] == pytest.approx(1 - 0.05 / 0.08)
    assert d["hybrid_reduction_vs_issgpr"] == pytest.approx(1 - 0.05 / 0.07)
    assert d["hybrid_better_than_both"] is True
    res["seed1"][HYBRID] = rows(0.08, 0.075, 0.075)
    assert summarize_r3("weave", res, 3)["per_seed"]["seed1"]["hybrid_better_than_both"] is False
    assert np.isfinite(d["reduction_vs_l1"])


def test_band_rms_splits_the_variance_by_frequency():
    from tools.residual_limits import band_rms
    dt = 0.01
    t = np.arange(2000) * dt                          # 20 s: whole periods of both tones
    x = np.stack([0.3 * np.sin(2 * np.pi * 0.25 * t) + 0.4 * np.sin(2 * np.pi * 5.0 * t),
                  0.5 * np.cos(2 * np.pi * 1.0 * t) + 2.0], axis=1)
    lo, mid, hi = band_rms(x, dt)
    assert lo == pytest.approx(0.3 / np.sqrt(2), rel=1e-9)
    assert mid == pytest.approx(0.5 / np.sqrt(2), rel=1e-9)
    assert hi == pytest.approx(0.4 / np.sqrt(2), rel=1e-9)
    total = np.sqrt(((x - x.mean(axis=0)) ** 2).sum(axis=1).mean())
    assert lo ** 2 + mid ** 2 + hi ** 2 == pytest.approx(total ** 2, rel=1e-12)
