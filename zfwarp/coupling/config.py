"""Scene block ``[ib]``: the delta function, the coupled scheme and the spreading a run uses."""

from __future__ import annotations

from dataclasses import dataclass

from zfwarp.config.parse import option
from zfwarp.kernels import delta


@dataclass(frozen=True)
class IBConfig:
    """Scene block ``[ib]``: a Lagrangian structure immersed in the fluid."""

    model_file: str | None = option(None, doc="a zfwarp structure model file (HDF5, model.h5), relative paths "
                                    "from the working directory; without it and without [structure], the "
                                    "default builder makes the structure (docs/structures.md)")
    delta: str = option("IB_5", doc="regularized delta function", choices=tuple(delta.KERNEL_NAMES))
    scheme: str = option("midpoint", doc="coupled time step", choices=("midpoint", "euler"))
    spreading: str = option("atomic", doc="how forces are spread, all with the same weights: atomic adds per "
                            "point; chunked (the points sorted into cells, a chunk's contributions summed in "
                            "registers, then one atomic add a face); or gathering per face from the sorted "
                            "points (no atomics)", choices=("atomic", "chunked", "gather"))
