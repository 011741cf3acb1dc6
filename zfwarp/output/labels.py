"""netCDF-style labels on a run's HDF5 datasets, so that netCDF readers (xarray with
``engine="h5netcdf"``) open timeseries.h5, structure.h5 and fields.h5 with named dimensions,
coordinates and units, and h5py users see what each array is.

A dimension is a dataset of its coordinate's values made an HDF5 dimension scale under its own name
(the name netCDF readers give the dimension, e.g. ``t_s``, ``x_cm``, ``point_index``); every other
dataset has its axes attached to the scales of its dimensions. Every dataset carries ``long_name``
and, where it is a number, ``units`` (read from the name's unit suffix: ``q_valve_ml_s`` -> ``ml/s``,
"1" for a count or an index).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# unit suffixes of dataset names, longest first
UNITS = (("_ml_s", "ml/s"), ("_cm_s", "cm/s"), ("_mmhg", "mmHg"), ("_dyn_cm2", "dyn/cm^2"), ("_erg", "erg"),
         ("_ul", "ul"), ("_cm", "cm"), ("_s", "s"))
COMPONENTS = ("x", "y", "z")


def column_units(name: str) -> str:
    """The unit a name carries ("1" for a count or a ratio)."""
    return next((unit for suffix, unit in UNITS if name.endswith(suffix)), "1")


@dataclass(frozen=True)
class Variable:
    """A dataset to write: what it is, the dimensions of its axes (a snapshot's after ``t_s``), and
    for a coordinate or a constant its values. ``units`` None: from the name; "": none (text)."""

    long_name: str
    dims: tuple[str, ...] = ()
    data: np.ndarray | None = None
    units: str | None = None


def describe(dataset, variable: Variable, dims: tuple[str, ...] | None = None) -> None:
    """``long_name`` and ``units`` on ``dataset``, and its axes attached to the dimension scales of
    ``dims`` (default the variable's), datasets of the same group."""
    dataset.attrs["long_name"] = variable.long_name
    units = column_units(dataset.name.rsplit("/", 1)[-1]) if variable.units is None else variable.units
    if units:
        dataset.attrs["units"] = units
    for axis, dim in enumerate(variable.dims if dims is None else dims):
        dataset.dims[axis].attach_scale(dataset.parent[dim])


def write_coordinate(h5, name: str, variable: Variable, **options):
    """The dataset ``name`` of the variable's values (``options``: h5py's, e.g. maxshape), made the
    dimension scale of the dimension ``name``."""
    import h5py

    data = variable.data
    if data is not None and np.asarray(data).dtype.kind in "US":
        data = np.asarray(data, dtype=object)
        options.setdefault("dtype", h5py.string_dtype())
    dataset = h5.create_dataset(name, data=data, **options)
    dataset.make_scale(name)
    describe(dataset, variable, ())
    return dataset


def component_coordinate() -> Variable:
    """The dimension of a vector's x, y, z, labelled by those letters."""
    return Variable("Cartesian component", data=np.array(COMPONENTS), units="")
