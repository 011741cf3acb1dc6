"""The pressure models of the two lumens, as the model (``timestepping.FSIModel``) takes them: an
inlet has ``pressure_dyn_cm2(t_s)``; an outlet ``outlet_pressure_dyn_cm2()``, ``advance(dt_s,
q_ml_s)``, ``state_dict()`` and ``load_state_dict()``. Made by hand, or from a scene:
``inlet_from_scene`` (the [inlet] waveform, else the constant pressure of [boundary.inlet]) and
``outlet_from_scene`` (the [outlet] RCR, else the constant of [boundary.outlet])."""

from __future__ import annotations

from zfwarp.config.units import mmhg_to_dyn_cm2

DEFAULT_CYCLE_S = 0.32  # the RCR's start-up is a fraction of a cycle; without a waveform, the paper's


class ConstantInlet:
    """A fixed inlet pressure (dyn/cm^2)."""

    def __init__(self, p_dyn_cm2: float = 0.0):
        self.p_dyn_cm2 = p_dyn_cm2

    def pressure_dyn_cm2(self, t_s: float) -> float:
        return self.p_dyn_cm2


class ConstantOutlet:
    """The outlet interface of ``boundary.rcr.RCROutlet`` for a fixed pressure (dyn/cm^2)."""

    def __init__(self, p_dyn_cm2: float = 0.0):
        self.p_dyn_cm2 = p_dyn_cm2

    def outlet_pressure_dyn_cm2(self) -> float:
        return self.p_dyn_cm2

    def advance(self, dt_s: float, q_ml_s: float) -> float:
        return self.p_dyn_cm2

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


def inlet_from_scene(scene):
    """The scene's inlet: its [inlet] waveform (a ``FourierWaveform``, whose ``period_s`` is the
    cycle), else the constant pressure of [boundary.inlet]."""
    if scene.inlet is not None:
        return scene.inlet.build(scene.source)
    return ConstantInlet(mmhg_to_dyn_cm2(scene.boundary.inlet.pressure_mmhg))


def outlet_from_scene(scene, inlet):
    """The scene's outlet: its [outlet] RCR (its start-up reads ``inlet``'s pressure and lasts a
    fraction of the inlet's cycle), else the constant pressure of [boundary.outlet]."""
    if scene.outlet is not None:
        return scene.outlet.build(getattr(inlet, "period_s", DEFAULT_CYCLE_S), p_ventricle=inlet.pressure_dyn_cm2)
    return ConstantOutlet(mmhg_to_dyn_cm2(scene.boundary.outlet.pressure_mmhg))
