"""zfwarp: immersed-boundary FSI of the zebrafish aortic valve, with NVIDIA Warp kernels.

The public API, in the order a script uses it::

    import zfwarp

    scene = zfwarp.load_scene("configs/zebrafish_small.toml")
    model = zfwarp.FSIModel.from_scene(scene, device="cpu")  # fluid + structure + inlet and outlet models
    sim = zfwarp.Simulation(model, stop_time_s=0.01,
                            callbacks=[zfwarp.Callback(print_flow, zfwarp.TimeInterval(1e-3))])
    sim.run()
    run = zfwarp.open_run("runs/zebrafish_small-...")       # a run directory: summary, time series, fields

Layers, each readable alone, data flowing one way: scenes, units, errors and devices in ``config``;
the grid and the fluid solver in ``fluid``; structures in ``structure`` and their construction in
``valve``; spreading and interpolation in ``coupling``; inlet and outlet models in ``boundary``;
stateless Warp kernels in ``kernels``; the model, its coupled step and the run loop in
``timestepping``; files in ``output``; metrics in ``analysis``; many runs in ``studies``; timings in
``performance``; exact answers in ``verification``. The model's parts, each from its scene block
or made by hand, are ``Grid``, ``FluidSolver``, the structure (``scene_structure``, or any
``StructureModel``; ``IBConfig`` says how it is immersed), and the inlet and outlet (``inlet_from_scene``, ``outlet_from_scene``);
examples/valve_small.py composes them. The top-level modules are the commands
(``python -m zfwarp.<command>``). The names below are imported on first use, so ``import zfwarp`` stays light (no Warp).
"""

__version__ = "0.1.0"

import importlib


def lazy_exports(package: str, exports: dict):
    """A module ``__getattr__`` that imports each exported name from its module on first use, so
    that importing the package stays light."""
    def __getattr__(name):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(exports[name]), name)
    return __getattr__


_API = {
    "load_scene": "zfwarp.config.scene",
    "scene_from_dict": "zfwarp.config.scene",
    "Scene": "zfwarp.config.scene",
    "Grid": "zfwarp.fluid.grid",
    "FluidSolver": "zfwarp.fluid.solver",
    "StructureModel": "zfwarp.structure.model",
    "IBConfig": "zfwarp.coupling.config",
    "inlet_from_scene": "zfwarp.boundary.lumens",
    "outlet_from_scene": "zfwarp.boundary.lumens",
    "FSIModel": "zfwarp.timestepping.model",
    "Simulation": "zfwarp.timestepping.simulation",
    "StabilityMonitor": "zfwarp.timestepping.stability",
    "WallTimeStop": "zfwarp.timestepping.simulation",
    "Callback": "zfwarp.timestepping.callbacks",
    "Writer": "zfwarp.timestepping.callbacks",
    "IterationInterval": "zfwarp.timestepping.schedules",
    "TimeInterval": "zfwarp.timestepping.schedules",
    "WallTimeInterval": "zfwarp.timestepping.schedules",
    "scene_structure": "zfwarp.timestepping.model",
    "scene_writers": "zfwarp.output.writers",
    "open_run": "zfwarp.output.results",
}

__all__ = ["__version__", *_API]
__getattr__ = lazy_exports("zfwarp", _API)
