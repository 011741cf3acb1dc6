"""Many runs at once: sweeps of scene parameters, accuracy-against-cost and stability studies, and
the Dask cluster they run on."""
