"""benchmarks/step_profile.py on the CPU: its kernel table accounts for the launched step."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_cpu_kernel_table_lists_each_launch_of_a_step_inside_its_wall_time(tmp_path):
    path = tmp_path / "profile.json"
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks/step_profile.py"), "--config",
                             str(ROOT / "configs/zebrafish_small.toml"), "--device", "cpu", "--steps", "10",
                             "--json", str(path)], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert result.returncode == 0, result.stderr
    out = json.loads(path.read_text())
    calls = {row["name"]: row["calls_per_step"] for row in out["kernels"]}
    # one step (10 // 10) of the default scene, with the CPU's kernels: three momentum components
    # (their interior and listed faces), one right-hand side, the stencils at X^n and X^{n+1/2}, one
    # spreading, the midpoint rule's two interpolations, one operator application a CG iteration
    assert (calls["momentum_predict_columns"], calls["momentum_predict_listed"], calls["pressure_rhs_columns"],
            calls["point_weights"], calls["spread_weighted"], calls["interpolate_weighted"]) == (3, 3, 1, 2, 1, 2)
    assert calls["cg_apply"] == out["kernels_cg_iterations_mean"] >= 1
    assert calls["memset"] >= 1  # the body force, zeroed each step
    # each activity is timed inside the steps' wall time, so their sum cannot exceed it
    assert 0 < out["kernels_ms_per_step"] <= out["kernels_launched_step_ms"]


def test_each_large_cpu_kernel_has_a_single_core_bound_that_it_does_not_beat(tmp_path):
    path = tmp_path / "bounds.json"
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks/cpu_kernel_bounds.py"), "--config",
                             str(ROOT / "configs/zebrafish_small.toml"), "--steps", "10", "--json", str(path)],
                            capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert result.returncode == 0, result.stderr
    out = json.loads(path.read_text())
    # a kernel of the step that takes a percent of its kernels' time and has no count of its work
    # would leave the table's gaps unaccounted for (a new or renamed kernel)
    large = [r["name"] for r in out["kernels"] if r["ms_step"] > 0.01 * out["kernels_ms_step"]]
    assert "interpolate_weighted" in large
    assert [name for name in large if "bound_ms" not in next(r for r in out["kernels"] if r["name"] == name)] == []
    # one core cannot move the bytes or do the flops faster than its measured rates: a kernel
    # faster than its bound has its work overcounted (load on the machine only slows the kernels)
    assert [(r["name"], r["times_bound"]) for r in out["kernels"] if r.get("times_bound", 1) < 1] == []


def test_the_cpu_kernel_bounds_name_a_bad_scene_in_one_line(tmp_path):
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks/cpu_kernel_bounds.py"), "--config",
                             str(tmp_path / "missing.toml")], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert result.returncode == 2
    assert "missing.toml" in result.stderr and "Traceback" not in result.stderr
