"""The command line's logging: no CUDA-driver warning on a CPU run, ``-q`` and ``-v``, and the
run log (``run.log``) that ``zfwarp simulate`` keeps in its run directory, appended to on
``--resume``, with the one-line error of a failed run.

The scene: the duct (16 x 16 x 32 cells, no structure) for a few steps.
"""

from __future__ import annotations

import logging
import os
import re
import select
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import warp as wp

from zfwarp.cli import LOG, configure_logging, run_log
from zfwarp.config.device import NO_DRIVER_LINE
from zfwarp.output.progress import Progress

DUCT = Path(__file__).resolve().parent.parent / "configs" / "duct.toml"
STAMP = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3} (DEBUG|INFO|WARNING|ERROR)\s+"
NO_DRIVER = NO_DRIVER_LINE.decode()


def simulate_on_a_terminal(*args) -> tuple[int, str, str]:
    """``python -m zfwarp.simulate ARGS`` with stderr on a pseudo-terminal (where the progress bar
    draws): (exit code, stdout, what reached the terminal)."""
    import fcntl
    import pty
    import struct
    import termios

    main, side = pty.openpty()
    fcntl.ioctl(side, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # a new one has 0 columns
    process = subprocess.Popen([sys.executable, "-m", "zfwarp.simulate", *args], stdout=subprocess.PIPE,
                               stderr=side, text=True)
    os.close(side)
    seen = b""
    while True:  # read as it goes, so a full terminal buffer never blocks the run
        ready, _, _ = select.select([main], [], [], 0.05)
        if ready:
            try:
                chunk = os.read(main, 65536)
            except OSError:  # the run closed its end
                chunk = b""
            if not chunk:
                break
            seen += chunk
        elif process.poll() is not None:
            break
    stdout = process.stdout.read()
    process.wait(timeout=300)
    os.close(main)
    return process.returncode, stdout, seen.decode(errors="replace")


@pytest.fixture(scope="module")
def duct_run(tmp_path_factory):
    """5 steps of the duct on a terminal, then resumed to 10 with -q."""
    out = tmp_path_factory.mktemp("duct") / "run"
    first = simulate_on_a_terminal("--config", str(DUCT), "--device", "cpu", "--steps", "5", "--out", str(out),
                                   "--no-pictures")
    log_after_first = (out / "run.log").read_text()
    resumed = simulate_on_a_terminal("--config", str(DUCT), "--device", "cpu", "--steps", "10", "--out", str(out),
                                     "--resume", "-q")
    return SimpleNamespace(out=out, first=first, resumed=resumed, log_after_first=log_after_first,
                           log=(out / "run.log").read_text())


@pytest.mark.skipif(wp.is_cuda_available(), reason="a machine with a CUDA driver gets no such warning anyway")
def test_a_cpu_run_prints_no_cuda_driver_warning(duct_run):
    code, stdout, terminal = duct_run.first
    assert code == 0, terminal
    assert NO_DRIVER not in stdout and NO_DRIVER not in terminal and "Warp CUDA" not in terminal
    assert "5/5" in terminal  # the progress bar drew on the terminal, and nothing else came with it


def test_the_run_log_holds_the_command_the_versions_the_device_and_the_closing_lines(duct_run):
    code, stdout, _ = duct_run.first
    assert code == 0
    lines = duct_run.log_after_first.splitlines()
    assert all(re.match(STAMP, line) for line in lines), lines
    text = [re.sub(STAMP, "", line) for line in lines]
    assert text[0] == f"command: zfwarp simulate --config {DUCT} --device cpu --steps 5 --out {duct_run.out} " \
                      "--no-pictures"
    assert re.match(rf"zfwarp \S+, Warp {re.escape(wp.__version__)}.*; device cpu \(CPU\); output ", text[1])
    printed = stdout.splitlines()
    assert printed[-1] == f"wrote {duct_run.out}/" and text[-len(printed):] == printed  # all it printed, in order


def test_q_keeps_the_results_drops_the_bar_and_resume_appends_to_the_run_log(duct_run):
    code, stdout, terminal = duct_run.resumed
    assert code == 0, terminal
    assert terminal.strip() == ""  # -q: no bar, no lines
    assert "resumed from" in stdout and stdout.splitlines()[-1] == f"wrote {duct_run.out}/"
    assert duct_run.log.startswith(duct_run.log_after_first)
    added = [re.sub(STAMP, "", line) for line in duct_run.log[len(duct_run.log_after_first):].splitlines()]
    assert added[0].startswith("command: zfwarp simulate ") and added[0].endswith("--resume -q")
    assert added[-len(stdout.splitlines()):] == stdout.splitlines()


def test_a_failed_run_leaves_its_one_line_error_in_the_run_log_and_v_prints_debug_lines(tmp_path, run_module):
    fragile = tmp_path / "fragile.toml"
    fragile.write_text(DUCT.read_text() + "\n[stability]\nmax_speed_cm_s = 1e-9\n")
    out = tmp_path / "run"
    result = run_module("zfwarp.simulate", "--config", str(fragile), "--device", "cpu", "--steps", "6", "--out",
                        str(out), "--no-progress", "-v")
    assert result.returncode == 3
    error = result.stderr.strip().splitlines()[-1]
    assert error.startswith("zfwarp simulate: error: unstable at step ")
    last = (out / "run.log").read_text().strip().splitlines()[-1]
    assert re.match(STAMP, last) and " ERROR " in last and last.endswith(error)
    assert f"command: zfwarp simulate --config {fragile}" in result.stderr  # -v: the debug lines on the console


@pytest.mark.skipif(wp.is_cuda_available(), reason="needs a machine without CUDA")
def test_device_cuda_without_cuda_is_one_line(tmp_path, capsys):
    from zfwarp import simulate
    from zfwarp.cli import run

    argv = ["--config", str(DUCT), "--device", "cuda", "--out", str(tmp_path / "run")]
    with pytest.raises(SystemExit) as stop:
        run(simulate.main, "zfwarp simulate", argv)
    assert stop.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "zfwarp simulate: error: --device cuda: no CUDA device is available here (try --device cpu)"]
    assert not (tmp_path / "run").exists()


@pytest.fixture
def logger_restored():
    """The zfwarp logger's handlers and level as they were before the test."""
    handlers, level = list(LOG.handlers), LOG.level
    yield
    for handler in [h for h in LOG.handlers if h not in handlers]:
        LOG.removeHandler(handler)
    LOG.setLevel(level)


def test_progress_lines_go_through_the_logger(tmp_path, capsys, logger_restored):
    """Off a terminal, the progress lines are INFO records: on the console at the default level,
    not with -q (WARNING), and in a run log either way."""
    record = SimpleNamespace(p_v_dyn_cm2=1333.2, p_ao_dyn_cm2=0.0, q_plane_ml_s=2e-3)
    sim = SimpleNamespace(model=SimpleNamespace(time_s=1e-3, step_count=4), record=record)
    for level, shown in ((logging.INFO, True), (logging.WARNING, False)):
        configure_logging(level)
        with run_log(tmp_path / f"{level}.log", "zfwarp test", []):
            progress = Progress(8, terminal=False, every_s=0.0)
            progress(sim)
            progress.close()
        err = capsys.readouterr().err
        assert ("step 4/8 (50%)" in err) is shown, err
        assert "step 4/8 (50%)" in (tmp_path / f"{level}.log").read_text()
        assert "P_V=1.000" in (tmp_path / f"{level}.log").read_text()
