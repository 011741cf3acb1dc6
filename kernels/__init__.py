"""Stateless Warp kernels: no I/O, no configuration; they take typed arrays, scalars and structs.

Imported as ``zfwarp.kernels`` (mapped from the top-level ``kernels/`` folder by pyproject.toml).
One module a verb: ``delta`` (the delta functions and the grid the points see), ``binning`` (the
points sorted into cells), ``spread``, ``interpolate``, ``forces``, ``mac`` (the staggered grid's
geometry and the step's parameters), ``momentum``, ``projection``, ``fluxes``, ``cg``,
``multigrid``, ``arrays``; ``laws`` is the link-law table, plain Python. Every Warp module
imports ``overloads`` first, which sets Warp's process-wide options.
"""
