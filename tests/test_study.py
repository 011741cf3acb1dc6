"""zfwarp.study without running a simulation: the error measure on series with a known answer, the
window metrics, the dominance flag, the bisection on fake runners, the table and charts from run
directories made by hand, and the one-line errors for bad study files."""

import dataclasses
import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from zfwarp import study
from zfwarp.cli import run
from zfwarp.config.units import ML_PER_NL, ML_PER_UL
from zfwarp.studies import study as study_lib
from zfwarp.studies.study_measure import device_class, dominated, largest_stable_dt, relative_l2, window_metrics
from zfwarp.studies.study_spec import load_study

SCENE = Path(__file__).resolve().parent.parent / "configs" / "zebrafish_small.toml"
COLUMNS = ("step", "t_s", "p_v_mmhg", "p_ao_mmhg", "q_inlet_ml_s", "q_valve_ml_s", "q_outlet_ml_s", "cg_iterations",
           "max_speed_cm_s", "leaflet_kinetic_energy_erg")


def test_relative_l2_of_two_sines_is_the_amplitude_ratio():
    # ||0.01 sin(4 pi t)|| / ||sin(2 pi t)|| over a whole period is exactly 0.01; the two series are
    # sampled differently (the union of their samples is used)
    t_ref = np.linspace(0.0, 1.0, 20001)
    t = np.linspace(0.0, 1.0, 14001)
    q_ref = np.sin(2 * np.pi * t_ref)
    q = np.sin(2 * np.pi * t) + 0.01 * np.sin(4 * np.pi * t)
    assert relative_l2(t, q, t_ref, q_ref, (0.0, 1.0)) == pytest.approx(0.01, rel=1e-6)
    assert relative_l2(t_ref, q_ref, t_ref, q_ref, (0.0, 1.0)) == 0.0


def test_relative_l2_only_sees_the_window():
    t = np.linspace(0.0, 2.0, 201)
    q_ref = np.full_like(t, 2.0)
    q = np.where(t < 1.0, 5.0, 2.2)  # far off before the window, 10 % off inside it
    assert relative_l2(t, q, t, q_ref, (1.0, 2.0)) == pytest.approx(0.1, rel=1e-12)


def test_window_metrics_of_a_square_wave():
    t = np.linspace(0.0, 1.0, 1001)
    q = np.where(t < 0.5, 2.0, -1.0) * ML_PER_UL  # 2 ul/s, then -1 ul/s
    series = {"t_cycle_s": t, "q_valve_ml_s": q, "p_v_mmhg": np.full_like(t, 3.0), "p_ao_mmhg": 1.0 + t,
              "max_speed_cm_s": 10 * t}
    m = window_metrics(series, (0.0, 1.0))
    # the jump is linear over one sample: forward and backward volumes lose a triangle each
    dt = 1e-3
    forward = (2.0 * (0.5 - dt) + 2.0 * dt * (2 / 3) / 2) * ML_PER_UL / ML_PER_NL
    backward = (1.0 * 0.5 + 1.0 * dt * (1 / 3) / 2) * ML_PER_UL / ML_PER_NL
    assert m["forward_volume_nl"] == pytest.approx(forward, rel=1e-9)
    assert m["backflow_volume_nl"] == pytest.approx(backward, rel=1e-9)
    assert m["net_volume_nl"] == pytest.approx(forward - backward, rel=1e-9)
    assert m["q_max_ul_s"] == pytest.approx(2.0) and m["q_min_ul_s"] == pytest.approx(-1.0)
    assert m["p_ao_mean_mmhg"] == pytest.approx(1.5) and m["gradient_peak_mmhg"] == pytest.approx(2.0)
    assert m["flow_reversal_s"] == pytest.approx(0.5 - dt + 2 / 3 * dt, rel=1e-9)
    assert m["max_speed_cm_s"] == pytest.approx(10.0)
    assert m["closure_s"] is None  # the backflow never decays
    q2 = np.where(t < 0.5, -1.0, -0.05) * ML_PER_UL  # backflow of 1 ul/s, then a leak of 5 %
    m2 = window_metrics({**series, "q_valve_ml_s": q2}, (0.0, 1.0))
    assert m2["closure_s"] == pytest.approx(0.5 - dt + dt * 0.9 / 0.95, rel=1e-9)


def test_dominance():
    rows = [{"label": "slow_bad", "wall_time_s": 10.0, "q_l2_error": 0.1, "device_class": "CPU"},
            {"label": "fast_good", "wall_time_s": 5.0, "q_l2_error": 0.05, "device_class": "CPU"},
            {"label": "faster_worse", "wall_time_s": 1.0, "q_l2_error": 0.5, "device_class": "CPU"},
            {"label": "tie", "wall_time_s": 5.0, "q_l2_error": 0.05, "device_class": "CPU"},
            {"label": "noise", "wall_time_s": 5.3, "q_l2_error": 0.051, "device_class": "CPU"},  # within the margins
            {"label": "gpu", "wall_time_s": 0.1, "q_l2_error": 0.001, "device_class": "GPU"},
            {"label": "unstable", "wall_time_s": 20.0, "q_l2_error": None, "device_class": "CPU"},
            {"label": "reference", "wall_time_s": 30.0, "q_l2_error": 0.0, "device_class": "CPU"}]
    flags = dominated(rows)
    # slow_bad: beaten by fast_good and tie (5 s, 0.05); the fastest of them is named (either)
    assert set(flags) == {"slow_bad"} and flags["slow_bad"] in ("fast_good", "tie")
    assert device_class("CPU") == "CPU" and device_class("NVIDIA H100 80GB HBM3") == "GPU"


@pytest.mark.parametrize("limit", [3.3e-6, 7.3e-6, 1.9e-5])
def test_bisection_finds_the_limit_of_a_fake_runner(limit):
    calls = []

    def is_stable(dt):
        calls.append(dt)
        return dt <= limit

    answer = largest_stable_dt(is_stable, 1e-6, 1e-4, ratio=1.05, max_runs=20)
    assert answer["converged"] and answer["stable_s"] <= limit < answer["unstable_s"]
    assert answer["unstable_s"] / answer["stable_s"] <= 1.05
    assert len(calls) == math.ceil(math.log2(math.log(100) / math.log(1.05)))  # halvings of log(high / low)
    assert all(t["stable"] == (t["dt_s"] <= limit) for t in answer["trials"])


def test_bisection_limits_and_checked_ends():
    capped = largest_stable_dt(lambda dt: dt <= 7e-6, 1e-6, 1e-4, ratio=1.01, max_runs=3)
    assert len(capped["trials"]) == 3 and not capped["converged"]
    assert capped["stable_s"] <= 7e-6 < capped["unstable_s"]
    always = largest_stable_dt(lambda dt: True, 1e-6, 1e-4, ratio=1.1, max_runs=5, check_high=True)
    assert always["stable_s"] == 1e-4 and always["unstable_s"] is None and len(always["trials"]) == 1
    never = largest_stable_dt(lambda dt: False, 1e-6, 1e-4, ratio=1.1, max_runs=5, check_low=True)
    assert never["stable_s"] is None and never["unstable_s"] == 1e-6


def _fake_run(run_dir: Path, q_ul_s, *, device="CPU", wall_s=10.0, offset_s=0.12, summary=True, scene_hash=None):
    """A run directory as simulate writes it: timeseries.h5 (with its scene in the attributes), summary.json."""
    run_dir.mkdir(parents=True)
    t = np.linspace(1.6e-4, 0.01, 62)
    data = {name: np.zeros_like(t) for name in COLUMNS}
    data.update(t_s=t, q_valve_ml_s=q_ul_s(t) * ML_PER_UL, p_v_mmhg=2.0 - t, p_ao_mmhg=2.0 + t, max_speed_cm_s=1 + t)
    with h5py.File(run_dir / "timeseries.h5", "w") as f:
        for name, values in data.items():
            f[name] = values
        f.attrs["scene_config"] = json.dumps({"precision": "float32", "grid": {"h_cm": 0.002},
                                              "time": {"dt_s": 8e-6}, "inlet": {"phase_offset_s": offset_s}})
    if summary:
        (run_dir / "summary.json").write_text(json.dumps({"device": device, "wall_time_s": wall_s, "steps": 1250,
                                                          "ms_per_step": wall_s / 1.25, "scene_hash": scene_hash}))


def _study_file(tmp_path: Path, extra: str = "") -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'scene = "{SCENE}"\nreference = "ref"\nwindow_s = [0.12, 0.13]\n'
                    '[set]\n"inlet.phase_offset_s" = 0.12\n[variants.ref]\n"time.dt_s" = 4e-6\n'
                    '[variants.coarse_dt]\n' + extra)
    return path


def test_table_and_chart_from_run_directories(tmp_path, capsys):
    path = _study_file(tmp_path)
    spec = load_study(path)
    out = tmp_path / "out"
    ref_hash, coarse_hash = (v.point.hash for v in spec.variants)
    out.mkdir()
    (out / "study.json").write_text('{"kind": "accuracy"}')  # what a study's first run leaves
    _fake_run(out / "runs" / "ref" / "simulate", lambda t: np.sin(100 * t), wall_s=20.0, scene_hash=ref_hash)
    _fake_run(out / "runs" / "coarse_dt" / "simulate", lambda t: 1.02 * np.sin(100 * t), wall_s=30.0,
              scene_hash=coarse_hash)
    _fake_run(tmp_path / "gpu_run", lambda t: 1.01 * np.sin(100 * t), device="NVIDIA H100 80GB HBM3", wall_s=2.0)
    _fake_run(tmp_path / "gpu_unstable", lambda t: np.sin(100 * t), summary=False)
    (tmp_path / "gpu_unstable" / "last_good_state.h5").write_bytes(b"")
    with pytest.raises(SystemExit) as stop:
        run(study.main, "python -m zfwarp.study", [str(path), "--out", str(out), "--chart-only",
                                                   "--add-run", f"h100={tmp_path / 'gpu_run'}",
                                                   "--add-run", str(tmp_path / "gpu_unstable")])
    assert stop.value.code == 0, capsys.readouterr().err
    rows = {r["label"]: r for r in json.loads((out / "study.json").read_text())["rows"]}
    assert rows["ref"]["q_l2_error"] == 0.0 and rows["ref"]["is_reference"]
    assert rows["coarse_dt"]["q_l2_error"] == pytest.approx(0.02, rel=1e-9)
    assert rows["coarse_dt"]["dominated_by"] == "ref"  # slower and less accurate
    assert rows["h100"]["device_class"] == "GPU" and rows["h100"]["q_l2_error"] == pytest.approx(0.01, rel=1e-9)
    assert rows["h100"]["dominated_by"] == ""  # not compared with the CPU runs
    assert rows["gpu_unstable"]["status"] == "unstable" and "q_l2_error" not in rows["gpu_unstable"]
    assert (out / "study.png").stat().st_size > 10_000 and (out / "study.csv").is_file()


def test_write_scenes_then_a_run_by_hand_is_read_back(tmp_path, capsys):
    path = _study_file(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as stop:
        run(study.main, "python -m zfwarp.study", [str(path), "--out", str(out), "--write-scenes"])
    assert stop.value.code == 0
    from zfwarp.config.scene import load_scene
    from zfwarp.studies.study_runs import done_record
    written = load_scene(out / "runs" / "ref" / "scene.toml")
    assert written.hash == load_study(path).variants[0].point.hash
    assert written.time.end_time_s == pytest.approx(0.01)  # the window's end, in run time
    _fake_run(out / "runs" / "ref" / "simulate", lambda t: np.sin(100 * t), scene_hash=written.hash)
    assert done_record(out / "runs" / "ref", written.hash)["status"] == "ok"
    assert done_record(out / "runs" / "coarse_dt", "other") is None
    # a run made when the scene hashed otherwise (another zfwarp): rerun, except to remake a chart
    assert done_record(out / "runs" / "ref", "an older hash") is None
    assert done_record(out / "runs" / "ref", "an older hash", any_hash=True)["status"] == "ok"


def test_stability_chart_renders(tmp_path):
    other = tmp_path / "other_study"  # another study's results, drawn in the map (``also``)
    other.mkdir()
    (other / "study.json").write_text(json.dumps({"kind": "stability", "rows": [
        {"label": "h10", "value": 1.0, "h_um": 10.0, "stable_dt_s": 2e-6, "unstable_dt_s": 2.2e-6}]}))
    path = tmp_path / "st.toml"
    path.write_text(f'kind = "stability"\nscene = "{SCENE}"\nwindow_s = [0.12, 0.13]\nalso = ["other_study"]\n[set]\n'
                    '"inlet.phase_offset_s" = 0.12\n[dt]\nlow_s = 4e-6\nhigh_s = 1.6e-5\n'
                    '[[points]]\nvalue = 1.0\n[[points]]\nvalue = 2.0\nscale = { "valve.alpha_dyn" = 2.0 }\n')
    spec = load_study(path)
    assert spec.also == (other,)
    assert spec.points[1].table["valve"]["alpha_dyn"] == pytest.approx(2 * 4.13663e5)
    rows = [{"label": "1", "value": 1.0, "h_um": 20.0, "stable_dt_s": 8e-6, "unstable_dt_s": 1e-5},
            {"label": "2", "value": 2.0, "h_um": 20.0, "stable_dt_s": 5e-6, "unstable_dt_s": 6e-6}]
    study_lib.stability_chart(tmp_path / "st.png", spec, rows)
    assert (tmp_path / "st.png").stat().st_size > 10_000


@pytest.mark.parametrize("text, words", [
    ('scene = "{scene}"\nreference = "a"\nwindow_s = [0.1, 0.2]\nwindw = 1\n[variants.a]\n', ("unknown key 'windw'",)),
    ('scene = "{scene}"\nreference = "a"\nwindow_s = [0.1, 0.2]\n[variants.a]\n"ib.dleta" = "IB_5"\n',
     ("[variants.a]", "unknown key 'dleta'")),
    ('scene = "{scene}"\nreference = "b"\nwindow_s = [0.1, 0.2]\n[variants.a]\n', ("reference = 'b'",)),
    ('scene = "{scene}"\nreference = "a"\nwindow_s = [0.2, 0.1]\n[variants.a]\n', ("window_s",)),
    (('kind = "stability"\nscene = "{scene}"\nwindow_s = [0.1, 0.2]\n[dt]\nlow_s = 2e-6\nhigh_s = 1e-6\n'
      '[[points]]\nvalue = 1\n'), ("high_s",)),
    (('kind = "stability"\nscene = "{scene}"\nwindow_s = [0.1, 0.2]\nalso = ["nowhere"]\n[dt]\nlow_s = 1e-6\n'
      'high_s = 2e-6\n[[points]]\nvalue = 1\n'), ("also", "'nowhere'", "no stability study's results")),
])
def test_bad_study_files(tmp_path, capsys, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text.format(scene=SCENE))
    with pytest.raises(SystemExit) as stop:
        run(study.main, "python -m zfwarp.study", [str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    for word in words:
        assert word in err[0], err[0]
    assert not (tmp_path / "out").exists()  # nothing written for a bad file


def test_bad_study_file_in_a_subprocess(tmp_path, run_module):
    path = tmp_path / "bad.toml"
    path.write_text(f'scene = "{SCENE}"\nreference = "a"\nwindow_s = [0.1, 0.2]\nvariant = 3\n[variants.a]\n')
    done = run_module("zfwarp.study", str(path))
    lines = [ln for ln in done.stderr.strip().splitlines() if not ln.startswith("Warp CUDA warning")]
    assert done.returncode == 2 and len(lines) == 1 and "unknown key 'variant'" in lines[0], done.stderr


def test_also_with_unreadable_results_is_one_line(tmp_path, capsys):
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "study.json").write_text("{not json")
    path = tmp_path / "st.toml"
    path.write_text(f'kind = "stability"\nscene = "{SCENE}"\nwindow_s = [0.12, 0.13]\nalso = ["broken"]\n'
                    '[dt]\nlow_s = 4e-6\nhigh_s = 1.6e-5\n[[points]]\nvalue = 1.0\n')
    with pytest.raises(SystemExit) as stop:
        run(study.main, "python -m zfwarp.study", [str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2 and len(err) == 1 and "'broken' holds no stability study's results" in err[0], err


@pytest.mark.parametrize("device, asked", [("cuda", {"GPU": 1}), ("cpu", None)])
def test_a_studys_runs_ask_for_a_gpu_each_when_they_run_on_cuda(tmp_path, monkeypatch, device, asked):
    """Under ``--gpus N`` every run holds one GPU resource, so two runs never share a GPU; the
    accuracy runs and the stability searches alike (the runs themselves are stubbed out)."""
    from zfwarp.studies.cluster import SerialClient

    class Recording(SerialClient):
        def __init__(self):
            self.asked = []

        def submit(self, fn, *args, **kwargs):
            self.asked.append(kwargs.get("resources"))
            return super().submit(fn, *args, **kwargs)

    # where the study calls them (it imports them by name), so that no run is made
    monkeypatch.setattr(study_lib, "run_simulate", lambda *a: {"status": "ok"})
    monkeypatch.setattr(study_lib, "bisect_point", lambda *a: {"status": "ok", "label": a[1]})
    accuracy = dataclasses.replace(load_study(_study_file(tmp_path)), device=device)
    client = Recording()
    study_lib.run_variants(accuracy, tmp_path / "acc", client)
    path = tmp_path / "st.toml"
    path.write_text(f'kind = "stability"\nscene = "{SCENE}"\nwindow_s = [0.12, 0.13]\ndevice = "{device}"\n[set]\n'
                    '"inlet.phase_offset_s" = 0.12\n[dt]\nlow_s = 4e-6\nhigh_s = 1.6e-5\n[[points]]\nvalue = 1.0\n')
    study_lib.run_stability(load_study(path), tmp_path / "st", client)
    assert client.asked == [asked] * 3  # two accuracy variants, one stability point
