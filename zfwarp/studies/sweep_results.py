"""A sweep's results: one CSV table, one chart (each metric against each parameter), HDF5 waveforms."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from zfwarp.studies.sweep_tasks import SIMULATE_DIR

_FIRST = ("index", "scene_hash", "status")
_LAST = ("wall_s", "worker", "error")


def rows(sweep, records: dict) -> list[dict]:
    """One row per point, in the sweep's order: its parameters, every metric, status and error."""
    table = []
    for point in sweep.points:
        record = records[point.hash]
        row = {"index": point.index, "scene_hash": point.hash, "status": record["status"], **point.values}
        row.update(record["metrics"])
        row.update({key: record.get(key, "") for key in _LAST})
        table.append(row)
    return table


def write_table(path: Path, sweep, table: list[dict]) -> None:
    metric_names = sorted({key for row in table for key in row} - set(_FIRST) - set(_LAST) - set(sweep.parameters))
    columns = [*_FIRST, *sweep.parameters, *metric_names, *_LAST]
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(table)


def write_chart(path: Path, sweep, table: list[dict], title: str) -> None:
    """Each chosen metric (rows) against each parameter (columns); colour: the next parameter."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [row for row in table if row["status"] == "ok"]
    params, metrics = sweep.parameters, [m for m in sweep.metrics if any(m in row for row in ok)]
    fig, axes = plt.subplots(max(len(metrics), 1), max(len(params), 1), squeeze=False,
                             figsize=(3.6 * max(len(params), 1), 2.8 * max(len(metrics), 1)))
    for c, param in enumerate(params):
        other = params[(c + 1) % len(params)] if len(params) > 1 else None
        for r, metric in enumerate(metrics):
            ax = axes[r, c]
            have = [row for row in ok if metric in row]
            colour = {"c": [row[other] for row in have], "cmap": "viridis"} if other else {}
            dots = ax.scatter([row[param] for row in have], [row[metric] for row in have], s=22, **colour)
            if other:
                bar = fig.colorbar(dots, ax=ax)
                bar.set_label(other, fontsize=7)
                bar.ax.tick_params(labelsize=7)
            ax.set_xlabel(param if r == len(metrics) - 1 else "", fontsize=8)
            ax.set_ylabel(metric if c == 0 else "", fontsize=8)
            ax.ticklabel_format(style="sci", scilimits=(-3, 4), useMathText=True)
            ax.tick_params(labelsize=7)
    failed = len(table) - len(ok)
    fig.suptitle(f"{title}: {len(ok)} points" + (f", {failed} failed (not shown)" if failed else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_waveforms(path: Path, sweep, points_dir: Path) -> int:
    """Every simulate point's time series in one HDF5 file, a group per scene hash; returns the count."""
    import h5py
    written = 0
    with h5py.File(path, "w") as out:
        for point in sweep.points:
            source = points_dir / point.hash / SIMULATE_DIR / "timeseries.h5"
            if not source.is_file():
                continue
            group = out.create_group(point.hash)
            with h5py.File(source, "r") as series:
                for name, data in series.items():
                    group.create_dataset(name, data=np.asarray(data))
            group.attrs["index"] = point.index
            group.attrs["values"] = json.dumps(point.values)
            written += 1
    return written
