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
    # one step (10 // 10) of the default scene: three momentum components, one right-hand side, one
    # spreading, the midpoint rule's two interpolations, one operator application a CG iteration
    assert (calls["momentum_predict"], calls["pressure_rhs"], calls["spread"], calls["interpolate"]) == (3, 1, 1, 2)
    assert calls["cg_apply"] == out["kernels_cg_iterations_mean"] >= 1
    assert calls["memset"] >= 1  # the body force, zeroed each step
    # each activity is timed inside the steps' wall time, so their sum cannot exceed it
    assert 0 < out["kernels_ms_per_step"] <= out["kernels_launched_step_ms"]
