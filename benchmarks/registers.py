"""Registers and spills a thread of each kernel's forward CUDA function, without a GPU.

    python benchmarks/registers.py [--arch 90] [zfwarp.kernels.momentum zfwarp.kernels.spread ...]

Warp writes a module's PTX for the given architecture (``wp.compile_aot_module``, no device needed);
CUDA's ``ptxas -v`` then reports what each function uses. A kernel's register count bounds how many
of its threads an SM keeps resident (65,536 registers an SM on sm_90: at 145 a thread, one block of
256), which is what made the one-kernel momentum predictor slow on the fine grid (docs/performance.md). Needs ``ptxas`` on PATH (a CUDA toolkit); Warp's PTX may declare a newer ``.version``
than that ptxas reads, so the line is lowered to ``--ptx-version`` (default 9.0).
"""

import argparse
import importlib
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

DEFAULT_MODULES = tuple(f"zfwarp.kernels.{m}" for m in (
    "momentum", "projection", "fluxes", "cg", "multigrid", "binning", "spread", "interpolate", "forces", "arrays"))
ENTRY = re.compile(r"Compiling entry function '(\w+?)_cuda_kernel_forward'")
USED = re.compile(r"Used (\d+) registers")
SPILL = re.compile(r"(\d+) bytes spill stores")


def kernel_registers(ptx: Path, arch: int, ptx_version: str) -> list[tuple[str, int, int]]:
    """(kernel, registers, spill-store bytes) of each forward kernel in the PTX file."""
    text = ptx.read_text(errors="replace").replace("\0", "")
    text = re.sub(r"^\.version \S+", f".version {ptx_version}", text, count=1, flags=re.M)
    fixed = ptx.with_suffix(".fixed.ptx")
    fixed.write_text(text)
    done = subprocess.run(["ptxas", f"-arch=sm_{arch}", "-v", str(fixed), "-o", str(fixed.with_suffix(".cubin"))],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"ptxas failed on {ptx.name}: {done.stderr.strip().splitlines()[-1]}")
    rows, name, spill = [], None, 0
    for line in done.stderr.splitlines():
        if (m := ENTRY.search(line)):
            name, spill = m.group(1), 0
        elif name and (m := SPILL.search(line)):
            spill = int(m.group(1))
        elif name and (m := USED.search(line)):
            rows.append((name, int(m.group(1)), spill))
            name = None
    return rows


def array_precision(overload_key: str) -> str:
    """float32 or float64: the scalar of the overload's float arrays (its key names each argument's
    type, arrays starting with 'a'); '-' for a kernel without float arrays."""
    arrays = [token for token in overload_key.split("_") if token.startswith("a")]
    if any(token.endswith("f4") for token in arrays):
        return "float32"
    return "float64" if any(token.endswith("f8") for token in arrays) else "-"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("modules", nargs="*", default=DEFAULT_MODULES)
    parser.add_argument("--arch", type=int, default=90)
    parser.add_argument("--ptx-version", default="9.0")
    args = parser.parse_args(argv)
    if shutil.which("ptxas") is None:
        print("registers: ptxas is not on PATH (it comes with a CUDA toolkit)", file=sys.stderr)
        return 2
    wp.config.quiet = True
    wp.init()
    print(f"{'kernel':40s} {'precision':>9s} {'registers':>9s} {'spill B':>8s}  (sm_{args.arch})")
    with tempfile.TemporaryDirectory() as where:
        for name in args.modules:
            module = importlib.import_module(name)
            ptx_files = wp.compile_aot_module(module, arch=args.arch, module_dir=where, use_ptx=True)
            labels = {}  # mangled name -> (kernel, precision), from the overloads' argument types
            for kernel in vars(module).values():
                if not isinstance(kernel, wp.Kernel):
                    continue
                if not kernel.overloads:  # not generic: one function
                    labels[kernel.get_mangled_name()] = (kernel.key, "-")
                for key, overload in kernel.overloads.items():
                    labels[overload.get_mangled_name()] = (kernel.key, array_precision(key))
            for ptx in ptx_files:
                for mangled, registers, spill in sorted(kernel_registers(Path(ptx), args.arch, args.ptx_version)):
                    kernel, precision = labels.get(mangled, (mangled, "?"))
                    print(f"{name.rsplit('.', 1)[-1] + '.' + kernel:40s} {precision:>9s} {registers:9d} {spill:8d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
