"""Two runs of the same scene compared bit for bit: every dataset of their newest checkpoints and
every column of their time series (a restructuring of the host code must leave both unchanged).

    python benchmarks/same_bits.py RUN_A RUN_B

Prints one line a dataset or column (equal bits; equal values where one version stores a count as
an integer and the other as a float; or the largest difference) and exits 1 if any differs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np


def _newest_checkpoint(run: Path) -> Path:
    found = sorted(run.glob("checkpoint_*.h5"))
    if not found:
        sys.exit(f"{run}: no checkpoint_*.h5 (a run directory of python -m zfwarp.simulate?)")
    return found[-1]


def _datasets(path: Path, group: str | None = None) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        root = f[group] if group else f
        return {name: root[name][...] for name in root if isinstance(root[name], h5py.Dataset)}


def compare(a: dict, b: dict, label: str) -> int:
    differ = 0
    for name in sorted(set(a) | set(b)):
        if name not in a or name not in b:
            print(f"{label} {name}: only in {'the first' if name in a else 'the second'}")
            differ += 1
            continue
        x, y = a[name], b[name]
        same = x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
        # a count stored as an integer by one version and as a float by the other: the same numbers
        retyped = (not same and x.shape == y.shape and "i" in (x.dtype.kind, y.dtype.kind)
                   and np.array_equal(x.astype(np.float64), y.astype(np.float64)))
        if same:
            print(f"{label} {name}: equal bits {x.dtype} {x.shape}")
        elif retyped:
            print(f"{label} {name}: equal values, {x.dtype} against {y.dtype} {x.shape}")
        else:
            gap = (float(np.max(np.abs(x.astype(float) - y.astype(float)))) if x.shape == y.shape else "shape")
            print(f"{label} {name}: DIFFERS ({gap})")
            differ += 1
    return differ


def main(argv) -> int:
    if len(argv) != 2:
        sys.exit(__doc__)
    runs = [Path(a) for a in argv]
    differ = compare(*(_datasets(_newest_checkpoint(r), "arrays") for r in runs), "checkpoint")
    differ += compare(*(_datasets(r / "timeseries.h5") for r in runs), "timeseries")
    print("all equal" if differ == 0 else f"{differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
