"""The points of a sweep or calibration (docs/sweeps.md): what a Dask worker runs for one point
(``run_point``), the client's loop that submits them and keeps their records (``run_points``), and
the one way every sweep and study runs ``zfwarp simulate`` (``simulate_process``).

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
from zfwarp.output import write_json
from zfwarp.studies.cluster import as_completed
from zfwarp.valve.build import build_valve

SIMULATE_DIR = "simulate"  # a simulate point's run directory, inside the point's directory


def scalars(summary: dict) -> dict:
    """The plain numbers of a summary: what goes into the sweep's table."""
    return {k: v for k, v in summary.items() if isinstance(v, numbers.Real) and not isinstance(v, bool)}


def _build_valve(scene, point_dir: Path, device: str) -> dict:
    return scalars(build_valve(scene.valve, scene.tube, scene_hash=scene.hash).summary)


def simulate_process(scene_file: Path, run_dir: Path, device: str, *options: str) -> subprocess.CompletedProcess:
    """``zfwarp simulate`` of one scene file into ``run_dir``, in its own process (it owns its
    device, and a crash takes only that process down); its output captured."""
    # -P when this process runs with it: the working directory must not shadow the installed zfwarp
    python = [sys.executable, "-P"] if sys.flags.safe_path else [sys.executable]
    command = python + ["-m", "zfwarp.simulate", "--config", str(scene_file), "--out", str(run_dir), "--no-progress",
                        "--device", device, *options]
    return subprocess.run(command, capture_output=True, text=True, check=False,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})


def _simulate(scene, point_dir: Path, device: str) -> dict:
    run_dir = point_dir / SIMULATE_DIR
    shutil.rmtree(run_dir, ignore_errors=True)  # what an earlier, failed attempt left
    done = simulate_process(point_dir / "scene.toml", run_dir, device)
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


def _done(point_dir: Path) -> dict | None:
    result = point_dir / "result.json"
    if result.is_file():
        record = json.loads(result.read_text())
        if record.get("status") == "ok":
            return record
    return None


def run_points(client, command: str, points, points_dir: Path, *, device: str = "cpu", resources=None,
               bar=None) -> tuple[dict, int]:
    """Records of ``points`` by scene hash: those done before read back, the others run as Dask tasks.

    Returns (records, how many were done before). Each record is written to
    points_dir/<hash>/result.json as soon as it arrives, so an interrupted sweep loses no finished point.
    """
    import tomli_w

    records = {p.hash: r for p in points if (r := _done(points_dir / p.hash)) is not None}
    reused = len(records)
    if bar is not None:
        bar.update(reused)
    todo = {p.hash: p for p in points if p.hash not in records}
    futures = {client.submit(run_point, command, p.scene, tomli_w.dumps(p.table), str(points_dir / p.hash),
                             device, key=f"{command}-{p.hash}-{time.time_ns()}", pure=False,
                             resources=resources or None): p for p in todo.values()}
    for future in as_completed(futures):
        point = futures[future]
        try:
            record = future.result()
        except Exception as err:  # noqa: BLE001 - the worker died under the task (KilledWorker) or similar
            record = {"status": "failed", "metrics": {}, "error": one_line(err)}
        record.update({"scene_hash": point.hash, "values": point.values})
        (points_dir / point.hash).mkdir(parents=True, exist_ok=True)
        write_json(points_dir / point.hash / "result.json", record)
        records[point.hash] = record
        if bar is not None:
            bar.update(1)
    return records, reused
