"""zfwarp: immersed-boundary FSI of the zebrafish aortic valve, with NVIDIA Warp kernels.

Layers, each readable alone: model construction (numpy/scipy) in ``zfwarp.valve``; stateless Warp
kernels in ``zfwarp.kernels``; solvers that own state and the time step in ``zfwarp.fluid``;
command-line entry points as ``python -m zfwarp.<command>``.
"""

__version__ = "0.1.0"
