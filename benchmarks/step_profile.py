"""Where a scene's step spends its time: the device's kernels one by one, the captured graph alone,
and the step as ``FSIModel.step`` runs it (with the host's work and read-backs).

    python benchmarks/step_profile.py --config configs/zebrafish_coarse_mask.toml --device cuda \
        [--steps 200] [--json FILE]

Numbers a step, after 20 steps from rest:
- ``step_ms``: ``FSIModel.step`` called ``--steps`` times (what the time loop of simulate pays,
  less its recording);
- ``graph_ms``: the step's captured graph replayed ``--steps`` times back to back (the device's
  time for the step; the host only launches);
- with an outlet block of K > 1 steps, ``block_step_ms`` and ``block_graph_ms``: the same through
  ``FSIModel.advance``, a block one graph, and its graph replayed alone, divided by K, after a
  first block that captures the graph (``block_capture_ms``, the whole first block, a cost a run
  pays once: timed apart so that it does not raise ``block_step_ms``);
- ``kernels``: every kernel, memset and copy of one launched step, summed by name over ``--steps`` /
  10 steps, from the state the replays above left and one step more (a solve from rest takes fewer
  CG iterations than one in a running flow); ``kernels_launched_step_ms``, those steps' wall time a
  step. On CUDA they are timed on the device by Warp's activity timing (``wp.timing_begin``); the
  solve's blocks of ``check_every`` iterations are captured graphs themselves, whose kernels the
  activity timing does not list: the table holds a solve's first iteration, and graph_ms less the
  table's sum is the rest of the solve and the gaps between kernels. On the CPU, where a launch
  returns when it has run, by the wall time of each launch, memset and copy (``CpuActivityTiming``):
  the whole solve is listed, and kernels_launched_step_ms less the table's sum is the host's Python
  between them.
Each comes with the mean CG iterations of its solves (``*_cg_iterations_mean``): the four run
different steps, whose solves may take different numbers of iterations, so compare their times
where these agree. The gap between step_ms and graph_ms is then the host's part: its read-backs
of the fluxes and the solve log, the outlet update, the launch.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import warp as wp

from zfwarp.config.scene import load_scene
from zfwarp.timestepping import FSIModel, scene_structure


def wall_ms(fn, count: int, device: str) -> float:
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(count):
        fn()
    wp.synchronize_device(device)
    return 1e3 * (time.perf_counter() - t0) / count


class CpuActivityTiming:
    """Warp's activity timing (``wp.timing_begin``) is CUDA's alone. A CPU launch runs to its end
    before it returns, so its wall time is its time: this wraps the launches (recorded and direct),
    the memsets and the copies while it is entered, keeping each call's wall time (ms) by name in
    ``calls``."""

    def __init__(self):
        self.calls = defaultdict(list)

    def _timed(self, name_of, fn):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            result = fn(*args, **kwargs)
            if not kwargs.get("record_cmd"):  # recording a launch runs nothing
                self.calls[name_of(args)].append(1e3 * (time.perf_counter() - t0))
            return result
        return wrapper

    def __enter__(self):
        self._saved = (wp.Launch.launch, wp.launch, wp.array.zero_, wp.copy)
        launch, direct, zero, copy = self._saved
        wp.Launch.launch = self._timed(lambda args: args[0].kernel.key, launch)
        wp.launch = self._timed(lambda args: args[0].key, direct)
        wp.array.zero_ = self._timed(lambda args: "memset", zero)
        wp.copy = self._timed(lambda args: "memcpy", copy)
        return self

    def __exit__(self, *exc):
        wp.Launch.launch, wp.launch, wp.array.zero_, wp.copy = self._saved


def kernel_table(scene, model, device: str, steps: int, state: dict) -> tuple[list[dict], float, float]:
    """The launched step's device activities from ``state``, summed by name, per step, largest first;
    the mean CG iterations of those steps; and the steps' wall time a step (ms), which holds the
    activities (on the CPU, each timed alone) and the host's work between them."""
    sim = FSIModel.from_scene(scene, device=device, structure=model, graph=False)
    sim.load_state_dict(state)
    # one step untimed: on the CPU the first touches of the new simulation's pages are a cost of
    # its first step alone (~35 ms of memsets in the coarse scene's, against 0.7 ms after)
    sim.step()
    before = len(sim.fluid.poisson.iterations)
    if wp.get_device(device).is_cuda:
        wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_MEMSET | wp.TIMING_MEMCPY)
        step_ms = wall_ms(sim.step, steps, device)
        total, count = defaultdict(float), defaultdict(int)
        for r in wp.timing_end():
            total[r.name] += r.elapsed
            count[r.name] += 1
    else:
        with CpuActivityTiming() as timing:
            step_ms = wall_ms(sim.step, steps, device)
        total = {name: sum(times) for name, times in timing.calls.items()}
        count = {name: len(times) for name, times in timing.calls.items()}
    rows = [{"name": name, "ms_per_step": total[name] / steps, "calls_per_step": count[name] / steps}
            for name in total]
    sim.fluid.poisson.finish()
    iterations = float(np.mean(sim.fluid.poisson.iterations[before:]))
    return sorted(rows, key=lambda row: -row["ms_per_step"]), iterations, step_ms


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    wp.init()
    scene = load_scene(args.config)
    model, _ = scene_structure(scene)
    out = {"scene": scene.name, "device": wp.get_device(args.device).name, "steps": args.steps,
           "outlet_every_steps": scene.outlet.update_every_steps if scene.outlet is not None else 1}

    sim = FSIModel.from_scene(scene, device=args.device, structure=model)
    poisson = sim.fluid.poisson
    # room in the solve log for the replays below (before any graph is captured: they write to it)
    poisson.set_log_capacity(max(args.steps, sim.outlet_every_steps))

    def iterations_since(count: int) -> float:
        """The mean CG iterations of the solves after the first ``count`` (each path's states differ,
        and so may its solves: compare times only where these agree)."""
        poisson.finish()
        return float(np.mean(poisson.iterations[count:] or [0]))

    for _ in range(20):
        sim.step()
    out["graph"] = sim.graph
    before = len(poisson.iterations)
    out["step_ms"] = wall_ms(sim.step, args.steps, args.device)
    out["step_cg_iterations_mean"] = iterations_since(before)
    if sim.graph:
        before = len(poisson.iterations)
        out["graph_ms"] = wall_ms(lambda: wp.capture_launch(sim.graphs.step_graph), args.steps, args.device)
        out["graph_cg_iterations_mean"] = iterations_since(before)
        block = sim.outlet_every_steps
        if block > 1:
            while sim.steps_into_block:  # to a block's start
                sim.step()
            blocks = max(1, args.steps // block)
            # the first block captures its graph (its launches and the instantiation):
            # timed apart, so that block_step_ms is the time loop's steady cost
            out["block_capture_ms"] = wall_ms(lambda: sim.advance(block), 1, args.device)
            before = len(poisson.iterations)
            out["block_step_ms"] = wall_ms(lambda: sim.advance(block), blocks, args.device) / block
            out["block_step_cg_iterations_mean"] = iterations_since(before)
            before = len(poisson.iterations)
            out["block_graph_ms"] = wall_ms(lambda: wp.capture_launch(sim.graphs.block_graph), blocks,
                                            args.device) / block
            out["block_graph_cg_iterations_mean"] = iterations_since(before)
    rows, iterations, launched_ms = kernel_table(scene, model, args.device, max(1, args.steps // 10),
                                                 sim.state_dict())
    out["kernels"] = rows
    out["kernels_cg_iterations_mean"] = iterations
    out["kernels_launched_step_ms"] = launched_ms
    out["kernels_ms_per_step"] = sum(r["ms_per_step"] for r in rows)
    out["launches_per_step"] = sum(r["calls_per_step"] for r in rows)
    text = json.dumps(out, indent=1)
    if args.json:
        args.json.write_text(text + "\n")
    summary = {k: v for k, v in out.items() if k != "kernels"}
    print(json.dumps(summary))
    for row in out.get("kernels", [])[:30]:
        print(f"{row['ms_per_step']:9.4f} ms {row['calls_per_step']:6.1f}x  {row['name']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
