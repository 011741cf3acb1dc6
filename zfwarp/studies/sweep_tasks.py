"""What a Dask worker runs for one point of a sweep or calibration (docs/sweeps.md).

A point's failure is its result: ``run_point`` catches every exception and returns it as one line,
so a scene the solver cannot build is a row of the table and not the end of the sweep.
"""

from __future__ import annotations

import json
import numbers
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from zfwarp.config.errors import ZfwarpError
from zfwarp.valve.build import build_valve

SIMULATE_DIR = "simulate"  # a simulate point's run directory, inside the point's directory


def scalars(summary: dict) -> dict:
    """The plain numbers of a summary: what goes into the sweep's table."""
    return {k: v for k, v in summary.items() if isinstance(v, numbers.Real) and not isinstance(v, bool)}


def _build_valve(scene, point_dir: Path, device: str) -> dict:
    return scalars(build_valve(scene.valve, scene.tube, scene_hash=scene.hash).summary)


def _simulate(scene, point_dir: Path, device: str) -> dict:
    # simulate runs in its own process: it owns its device, and a crash takes only that process down.
    run_dir = point_dir / SIMULATE_DIR
    shutil.rmtree(run_dir, ignore_errors=True)  # what an earlier, failed attempt left
    command = [sys.executable, "-m", "zfwarp.simulate", "--config", str(point_dir / "scene.toml"),
               "--out", str(run_dir), "--no-progress", "--device", device]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        lines = done.stderr.strip().splitlines()
        raise RuntimeError(f"simulate exit code {done.returncode}: {lines[-1] if lines else 'no message'}")
    return scalars(json.loads((run_dir / "summary.json").read_text()))


RUNNERS = {"build_valve": _build_valve, "simulate": _simulate}


def one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text if isinstance(err, ZfwarpError) else f"{type(err).__name__}: {text}"


def _worker_address() -> str:
    """The Dask worker running this task, or "this process" (``--serial``: no Dask worker)."""
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return "this process"


def run_point(command: str, scene, scene_toml: str, point_dir: str, device: str = "cpu") -> dict:
    """Run one point; returns its record: status, metrics or error, worker and timing."""
    point_dir = Path(point_dir)
    point_dir.mkdir(parents=True, exist_ok=True)
    (point_dir / "scene.toml").write_text(scene_toml)
    started = time.time()
    try:
        record = {"status": "ok", "metrics": RUNNERS[command](scene, point_dir, device), "error": ""}
    except Exception as err:  # noqa: BLE001 - any failure of a point is recorded, never raised
        record = {"status": "failed", "metrics": {}, "error": one_line(err)}
    record.update({"worker": _worker_address(), "pid": os.getpid(), "started_s": started,
                   "finished_s": time.time(), "wall_s": round(time.time() - started, 3)})
    return record
