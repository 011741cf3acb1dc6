"""Time stepping: the model of a run's physics (``FSIModel``), its captured steps (``graphs``), and
the run loop (``Simulation``) with its schedules and callbacks. The names are imported on first use,
so that a scene (which reads ``timestepping.config``) does not load the model."""

from zfwarp import lazy_exports

_EXPORTS = {
    "Callback": "zfwarp.timestepping.callbacks", "Writer": "zfwarp.timestepping.callbacks",
    "FSIModel": "zfwarp.timestepping.model", "StepRecord": "zfwarp.timestepping.model",
    "scene_structure": "zfwarp.timestepping.model",
    "IterationInterval": "zfwarp.timestepping.schedules", "TimeInterval": "zfwarp.timestepping.schedules",
    "WallTimeInterval": "zfwarp.timestepping.schedules",
    "Simulation": "zfwarp.timestepping.simulation", "WallTimeLimit": "zfwarp.timestepping.simulation",
}

__all__ = sorted(_EXPORTS)
__getattr__ = lazy_exports("zfwarp.timestepping", _EXPORTS)
