"""What a Dask worker runs for a study (docs/studies.md): one simulate, or one point's bisection.

A run is ``zfwarp simulate`` in its own process (``sweep_tasks.simulate_process``, as a sweep's).
Its status: ``ok`` (exit 0), ``unstable`` (exit 3: the run stopped itself), ``failed`` (anything
else). What the study does not read is deleted after the run (checkpoints, fields, the last good
state, the built model): a study keeps summary.json, timeseries.h5 and the log.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path

from zfwarp.studies.study_measure import largest_stable_dt
from zfwarp.studies.study_spec import with_dt
from zfwarp.studies.sweep_tasks import SIMULATE_DIR, simulate_process

RESULT = "result.json"
_BULKY = ("checkpoint_*.h5", "fields.h5", "last_good_state.h5", "model.h5", "structure.h5")
_UNSTABLE_AT = re.compile(r"unstable at step (\d+), t = ([0-9.eE+-]+) s")


def _prune(run_dir: Path) -> None:
    for pattern in _BULKY:
        for path in run_dir.glob(pattern):
            path.unlink(missing_ok=True)
    shutil.rmtree(run_dir / "vtk", ignore_errors=True)


def done_record(point_dir: Path, scene_hash: str, any_hash: bool = False) -> dict | None:
    """The record of a run of this very scene made before (result.json, or a summary.json with its hash).

    ``any_hash``: the record whatever scene hash it has (remaking a chart from runs made by a zfwarp
    whose scenes hash differently, e.g. before an option was added)."""
    result = point_dir / RESULT
    if result.is_file():
        record = json.loads(result.read_text())
        if (any_hash or record.get("scene_hash") == scene_hash) and record.get("status") in ("ok", "unstable"):
            return record
    summary = point_dir / SIMULATE_DIR / "summary.json"
    if summary.is_file() and (any_hash or json.loads(summary.read_text()).get("scene_hash") == scene_hash):
        record = {"status": "ok", "returncode": 0, "scene_hash": scene_hash, "process_wall_s": None,
                  "error": "", "adopted": True}
        (point_dir / RESULT).write_text(json.dumps(record, indent=1))
        return record
    return None


def run_simulate(scene_toml: str, scene_hash: str, point_dir: str, device: str = "cpu") -> dict:
    """Run one scene into point_dir/simulate; returns (and writes to point_dir/result.json) its record."""
    point_dir = Path(point_dir)
    earlier = done_record(point_dir, scene_hash)
    if earlier is not None:
        return earlier
    run_dir = point_dir / SIMULATE_DIR
    shutil.rmtree(run_dir, ignore_errors=True)
    point_dir.mkdir(parents=True, exist_ok=True)
    (point_dir / "scene.toml").write_text(scene_toml)
    started = time.perf_counter()
    done = simulate_process(point_dir / "scene.toml", run_dir, device, "--no-pictures")
    wall = time.perf_counter() - started
    (point_dir / "simulate.log").write_text(done.stdout + done.stderr)
    status = {0: "ok", 3: "unstable"}.get(done.returncode, "failed")
    lines = [line for line in done.stderr.strip().splitlines() if "error:" in line] or done.stderr.strip().splitlines()
    record = {"status": status, "returncode": done.returncode, "scene_hash": scene_hash,
              "process_wall_s": round(wall, 3), "error": "" if status == "ok" else (lines[-1] if lines else ""),
              "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
    found = _UNSTABLE_AT.search(done.stderr)
    if found:
        record["unstable_step"], record["unstable_time_s"] = int(found.group(1)), float(found.group(2))
    _prune(run_dir)
    (point_dir / RESULT).write_text(json.dumps(record, indent=1))
    return record


def bisect_point(table: dict, label: str, search: dict, point_dir: str, device: str = "cpu") -> dict:
    """The largest stable dt of one stability point: its runs in point_dir/dt_<dt>/, one after the other."""
    import tomli_w

    runs = []

    def is_stable(dt_s: float) -> bool:
        point = with_dt(table, dt_s, f"stability point {label}")
        record = run_simulate(tomli_w.dumps(point.table), point.hash, str(Path(point_dir) / f"dt_{dt_s:.4e}"), device)
        runs.append({"dt_s": dt_s, **record})
        if record["status"] == "failed":
            raise RuntimeError(f"dt = {dt_s:.4g} s: {record['error']}")
        return record["status"] == "ok"

    try:
        answer = largest_stable_dt(is_stable, **search)
        answer.update(status="ok", error="")
    except Exception as err:  # noqa: BLE001 - a failed run ends this point's search, not the study
        answer = {"status": "failed", "error": " ".join(str(err).split()), "stable_s": None, "unstable_s": None}
    answer.update(label=label, runs=runs)
    Path(point_dir).mkdir(parents=True, exist_ok=True)
    (Path(point_dir) / RESULT).write_text(json.dumps(answer, indent=1))
    return answer
