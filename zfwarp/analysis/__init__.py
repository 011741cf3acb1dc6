"""What a run reports: the cycle's flow and pressure metrics from the time series (``cycle``), the
leaflet mechanics from the structure (``mechanics``), and the paper's values beside them, each marked
calibrated or predicted (``paper``). numpy only."""
