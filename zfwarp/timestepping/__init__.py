"""Time stepping: the model of a run's physics (``FSIModel``), its captured steps (``graphs``), and
the run loop (``Simulation``) with its schedules and callbacks."""

from zfwarp.timestepping.callbacks import Callback, Writer
from zfwarp.timestepping.model import FSIModel, StepRecord, scene_structure
from zfwarp.timestepping.schedules import IterationInterval, TimeInterval, WallTimeInterval
from zfwarp.timestepping.simulation import Simulation, WallTimeLimit

__all__ = ["Callback", "FSIModel", "IterationInterval", "Simulation", "StepRecord", "TimeInterval",
           "WallTimeInterval", "WallTimeLimit", "Writer", "scene_structure"]
