"""Copy a run directory, keeping only the snapshots the report and the pictures read, so that a run
made on a machine without pyvista (the GPU machines) can travel back small:

    python benchmarks/thin_run.py RUN_DIR OUT_DIR

Copies summary.json, timeseries.h5, model.h5 and the inlet coefficients; from structure.h5 and
fields.h5 it keeps the snapshots nearest peak systole and the diastolic instant of the summary's
cycle metrics (run python -m zfwarp.report RUN_DIR first).
"""

import json
import shutil
import sys
from pathlib import Path

import h5py
import numpy as np


def thin(source: Path, target: Path, instants: list[float]) -> None:
    with h5py.File(source, "r") as f, h5py.File(target, "w") as g:
        t = f["t_s"][...]
        keep = sorted({int(np.argmin(np.abs(t - s))) for s in instants}) if len(t) else []
        for key, value in f.attrs.items():
            g.attrs[key] = value
        # the xdmf group (fields.xdmf's copies) stays behind: the thinned run is read through vtk/, not fields.xdmf;
        # the snapshots (t_s and the arrays over it) are the resizable datasets, the coordinates and constants not
        for name, data in ((n, d) for n, d in f.items() if isinstance(d, h5py.Dataset)):
            g.create_dataset(name, data=data[keep] if data.maxshape and data.maxshape[0] is None else data[...])


def main(run_dir: Path, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    summary = json.loads((run_dir / "summary.json").read_text())
    instants = [summary[k] for k in ("peak_systole_s", "diastole_s") if summary.get(k) is not None]
    for name in ("summary.json", "timeseries.h5", "model.h5", "inlet_waveform_coefficients.txt"):
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, out / name)
    for name in ("structure.h5", "fields.h5"):
        if (run_dir / name).is_file():
            thin(run_dir / name, out / name, instants)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
