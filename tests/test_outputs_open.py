"""The run's files open in other tools: xarray reads timeseries.h5 with time as its coordinate and
every column's unit."""

from __future__ import annotations

import numpy as np
import pytest

from zfwarp.output.labels import column_units
from zfwarp.output.timeseries import TimeseriesWriter

xr = pytest.importorskip("xarray")  # in the [test] extra; h5netcdf is its HDF5 engine


def test_column_units_come_from_the_names():
    assert [column_units(n) for n in ("t_s", "p_v_mmhg", "q_valve_ml_s", "max_speed_cm_s", "step",
                                      "leaflet_kinetic_energy_erg")] == ["s", "mmHg", "ml/s", "cm/s", "1", "erg"]


def test_xarray_opens_a_time_series_with_time_as_its_coordinate_also_after_a_resume(tmp_path):
    path = tmp_path / "timeseries.h5"
    columns = ["step", "t_s", "p_v_mmhg", "q_valve_ml_s", "cg_iterations"]
    with TimeseriesWriter(path, columns, {"scene": "x"}, flush_every=3) as writer:
        for n in range(1, 9):
            writer.append({"step": n, "t_s": 1e-5 * n, "p_v_mmhg": 0.1 * n, "q_valve_ml_s": -n, "cg_iterations": 7})
    with TimeseriesWriter.resume(path, 5) as writer:  # rows after step 5 are dropped and computed again
        writer.append({"step": 6, "t_s": 6e-5, "p_v_mmhg": 0.6, "q_valve_ml_s": -6.0, "cg_iterations": 8})
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        assert list(ds.coords) == ["t_s"] and ds.sizes["t_s"] == 6
        np.testing.assert_allclose(ds["t_s"].values, 1e-5 * np.arange(1, 7))
        np.testing.assert_array_equal(ds["step"].values, np.arange(1, 7))
        assert ds["step"].dtype == np.int64 and ds["cg_iterations"].values.tolist() == [7] * 5 + [8]
        assert ds["q_valve_ml_s"].attrs["units"] == "ml/s" and ds["t_s"].attrs["units"] == "s"
        assert ds["q_valve_ml_s"].sel(t_s=3e-5, method="nearest").item() == -3.0
        assert ds.attrs["scene"] == "x"
