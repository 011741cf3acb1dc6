"""Sweeps and calibration on an in-process Dask LocalCluster: real builds at N = 24, one failing point."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from test_valve_command import one_line_error

from zfwarp.studies.calibration import Evaluations, calibrate
from zfwarp.config.errors import ConfigError
from zfwarp.config.parse import read_toml
from zfwarp.studies.cluster import SerialClient, as_completed, check_resources
from zfwarp.studies.sweep_spec import load_sweep
from zfwarp.sweep import run_sweep
from zfwarp.valve.build import build_valve
from zfwarp.valve.config import TubeConfig, ValveConfig

ZEBRAFISH = Path(__file__).resolve().parent.parent / "configs" / "zebrafish.toml"
N = 24
# alpha = 100 dyn is a valid value the builder cannot build (its open configuration has no root): the failing point
TINY = f"""
scene = "{ZEBRAFISH}"
[set]
valve.n_circumferential = {N}
[grid]
"valve.alpha_dyn" = [4.0e5, 4.3e5, 100.0]
[resources]
GPU = 1
"""
COMPARED = ("free_edge_length_um", "leaflet_height_um", "mean_tangent_modulus_circ", "mean_tangent_modulus_radial",
            "n_points", "n_links")


@pytest.fixture(scope="module")
def client():
    """Two in-process workers of two threads, each offering one 'GPU': at most one point runs on each."""
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=2, processes=False, resources={"GPU": 1},
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


def sweep_file(tmp_path, text=TINY):
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def test_tiny_sweep_records_the_failure_matches_direct_builds_and_skips_done_points(tmp_path, client):
    sweep, out = load_sweep(sweep_file(tmp_path)), tmp_path / "out"
    summary = run_sweep(sweep, out, client, progress=False)
    assert (summary["points"], summary["ran"], summary["failed"]) == (3, 3, 1)
    table = list(csv.DictReader((out / "results.csv").open()))
    assert [row["status"] for row in table] == ["ok", "ok", "failed"]
    assert table[2]["error"] and table[2]["free_edge_length_um"] == ""
    assert summary["failures"] == [{"index": 2, "error": table[2]["error"]}]
    for row in table[:2]:
        direct = build_valve(ValveConfig(n_circumferential=N, alpha_dyn=float(row["valve.alpha_dyn"])),
                             TubeConfig()).summary
        for key in COMPARED:
            assert float(row[key]) == pytest.approx(direct[key], rel=1e-12), key
    assert (out / "sweep.png").stat().st_size > 10_000

    # resource GPU = 1 per task on workers offering 1: no two points overlapped on one worker
    records = [json.loads(p.read_text()) for p in (out / "points").glob("*/result.json")]
    for worker in {r["worker"] for r in records}:
        spans = sorted((r["started_s"], r["finished_s"]) for r in records if r["worker"] == worker)
        assert all(a[1] <= b[0] for a, b in zip(spans, spans[1:])), spans

    # again: the two done points are read back, only the failed one runs
    done = {row["scene_hash"]: (out / "points" / row["scene_hash"] / "result.json").stat().st_mtime_ns
            for row in table[:2]}
    again = run_sweep(load_sweep(sweep_file(tmp_path)), out, client, progress=False)
    assert (again["done_before"], again["ran"], again["failed"]) == (2, 1, 1)
    assert {h: (out / "points" / h / "result.json").stat().st_mtime_ns for h in done} == done
    assert list(csv.DictReader((out / "results.csv").open()))[:2] == table[:2]


def test_serial_client_runs_the_sweep_in_this_process_in_order(tmp_path):
    """``--serial`` (no Dask): the same points as direct builds, the failure recorded, one after another."""
    sweep, out = load_sweep(sweep_file(tmp_path)), tmp_path / "out"
    summary = run_sweep(sweep, out, SerialClient(), progress=False)
    assert (summary["points"], summary["ran"], summary["failed"], summary["workers"]) == (3, 3, 1, 1)
    table = list(csv.DictReader((out / "results.csv").open()))
    assert [row["status"] for row in table] == ["ok", "ok", "failed"]
    for row in table[:2]:
        direct = build_valve(ValveConfig(n_circumferential=N, alpha_dyn=float(row["valve.alpha_dyn"])),
                             TubeConfig()).summary
        for key in COMPARED:
            assert float(row[key]) == pytest.approx(direct[key], rel=1e-12), key
    records = sorted((json.loads(p.read_text()) for p in (out / "points").glob("*/result.json")),
                     key=lambda r: r["started_s"])
    assert {r["worker"] for r in records} == {"this process"}
    assert all(a["finished_s"] <= b["started_s"] for a, b in zip(records, records[1:]))


def test_serial_futures_run_once_when_asked_and_keep_their_error():
    calls = []

    def task(x):
        calls.append(x)
        if x < 0:
            raise ValueError(f"negative {x}")
        return 2 * x

    client = SerialClient()
    futures = [client.submit(task, x, key=f"k{x}", pure=False, resources={"GPU": 1}) for x in (3, -1, 5)]
    assert calls == []  # deferred until asked for
    assert list(as_completed(futures)) == futures  # the submitted order
    assert futures[2].result() == 10 and futures[0].result() == 6 and futures[0].result() == 6
    with pytest.raises(ValueError, match="negative -1"):
        futures[1].result()
    with pytest.raises(ValueError, match="negative -1"):
        futures[1].result()
    assert calls == [5, 3, -1]  # each ran once
    check_resources(client, {"GPU": 1})  # in-process tasks take what the process has: no error


def test_a_different_sweep_does_not_write_into_another_sweeps_results(tmp_path, client):
    out = tmp_path / "out"
    (out / "points").mkdir(parents=True)
    (out / "sweep.json").write_text(json.dumps({"identity": {"command": "simulate", "device": "cpu"}}))
    with pytest.raises(ConfigError, match="--overwrite"):
        run_sweep(load_sweep(sweep_file(tmp_path)), out, client, progress=False)


def test_calibration_recovers_the_parameters_that_made_the_target(tmp_path, client):
    """Targets: the N = 24 geometry at the paper's alpha and beta; start 10-20 % away from them."""
    paper = ValveConfig(n_circumferential=N)
    made = build_valve(paper, TubeConfig()).summary
    targets = {m: made[m] for m in ("free_edge_length_um", "leaflet_height_um")}
    names = ["valve.alpha_dyn", "valve.beta_dyn"]
    evaluations = Evaluations(client, read_toml(ZEBRAFISH), names, targets, tmp_path / "points", "test")
    evaluations.tolerance_um = 1e-6
    (stage,) = calibrate(evaluations, np.array([3.6e5, 1.7e4]), [N], 30)
    assert stage["residual_um"] <= 1e-6
    assert stage["parameters"]["valve.alpha_dyn"] == pytest.approx(paper.alpha_dyn, rel=1e-5)
    assert stage["parameters"]["valve.beta_dyn"] == pytest.approx(paper.beta_dyn, rel=1e-5)
    assert len(evaluations.log) == stage["builds"] < 30


@pytest.mark.parametrize("text, words", [
    ('scene = "{z}"\n[grid]\n"valve.alpah_dyn" = [1.0]', ["alpah_dyn", "expected one of", "alpha_dyn"]),
    ('scene = "{z}"\n[grid]\n"valve.alpha_dyn" = [-1.0]', ["alpha_dyn = -1.0", "expected a value > 0"]),
    ('scene = "{z}"\n[grid]\n"valve.beta_dyn" = {{ start = 1.0, stop = 2.0 }}', ["beta_dyn", "num = N"]),
    ('scene = "{z}"\n[grid]\n"valve.alpha_dyn" = [', ["not valid TOML"]),
])
def test_bad_sweep_files_are_one_line_errors(tmp_path, run_module, text, words):
    path = sweep_file(tmp_path, text.format(z=ZEBRAFISH))
    one_line_error(run_module("zfwarp.sweep", str(path), "--out", str(tmp_path / "out")), 2, str(path), *words)
    assert not (tmp_path / "out").exists()


def test_an_existing_directory_is_not_overwritten(tmp_path, run_module):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("earlier results")
    result = run_module("zfwarp.sweep", str(sweep_file(tmp_path)), "--out", str(tmp_path / "out"))
    one_line_error(result, 2, "--overwrite")
    assert (tmp_path / "out" / "keep.txt").read_text() == "earlier results"


def test_simulate_points_run_as_subprocesses_and_their_waveforms_are_gathered(tmp_path, client):
    """Ten steps of the duct from rest at two inlet pressures: the outflow is linear in the pressure."""
    import h5py
    duct = Path(__file__).resolve().parent.parent / "configs" / "duct.toml"
    text = (f'scene = "{duct}"\ncommand = "simulate"\n[set]\n"time.end_time_s" = 1.4e-5\n'
            '[grid]\n"boundary.inlet.pressure_mmhg" = [0.05, 0.1]\n')
    out = tmp_path / "out"
    summary = run_sweep(load_sweep(sweep_file(tmp_path, text)), out, client, progress=False)
    assert (summary["failed"], summary["waveforms"]) == (0, 2), summary
    table = list(csv.DictReader((out / "results.csv").open()))
    q = [float(row["q_outlet_ul_s"]) for row in table]
    assert q[1] == pytest.approx(2 * q[0], rel=1e-3)
    with h5py.File(out / "waveforms.h5") as gathered:
        for row in table:
            with h5py.File(out / "points" / row["scene_hash"] / "simulate" / "timeseries.h5") as own:
                assert set(gathered[row["scene_hash"]]) == set(own)
                for name in own:
                    assert np.array_equal(gathered[row["scene_hash"]][name][()], own[name][()]), name
