"""Scenes and the words users give: TOML scene files parsed into typed dataclasses (``parse``,
``scene``), units at the edges (``units``), the errors that reach users as one line (``errors``),
and devices and precisions as Warp objects (``device``)."""
