"""Scene block ``[output]``: what a run writes besides summary.json, and how often."""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.config.parse import option


@dataclass(frozen=True)
class OutputConfig:
    sample_every_steps: int = option(0, doc="steps between time-series rows; 0: about 2000 rows per cycle "
                                     "(or 200 per run without an [inlet] waveform)", ge=0)
    structure_every_s: float = option(0.0, doc="simulated time between saved leaflet positions (structure.h5, "
                                      "read for the leaflet mechanics); 0: 64 a cycle, at least 16 a run and its last step", ge=0.0)
    fields_every_s: float = option(0.0, doc="simulated time between snapshots of the fluid and all points "
                                   "(fields.h5: the VTK series and the pictures are made from it); 0: 16 a "
                                   "cycle (or 16 a run), at least 4 a run from fields_from_s, and one at the "
                                   "run's last step", ge=0.0)
    fields_from_s: float = option(0.0, doc="no fields.h5 snapshots before this time (s), to keep the file small",
                                  ge=0.0)
    checkpoint_every_steps: int = option(0, doc="steps between checkpoints (checkpoint_NNNNNNNNN.h5, the whole state, "
                                         "for --resume; one is also written at the end and on SIGINT/SIGTERM); "
                                         "0: 16 a cycle (or every 10000 steps without an [inlet] waveform)", ge=0)
    checkpoint_keep: int = option(3, doc="how many of the newest checkpoints are kept (a damaged newest one "
                                  "falls back to the one before)", ge=1)
    pictures: bool = option(True, doc="VTK series (vtk/), PNG pictures and the movie at the end of the run, where "
                            "pyvista, matplotlib and imageio are installed (zfwarp pictures makes them later)")
