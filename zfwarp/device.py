"""Devices and precisions: the one place that turns user words into Warp objects."""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import ConfigError

from . import kernels  # noqa: F401  (sets Warp options before any use)

_REAL = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}


def real_types(precision: str):
    """(Warp scalar type, numpy dtype) for 'float32' or 'float64'."""
    try:
        return _REAL[precision]
    except KeyError:
        raise ConfigError(f"precision = {precision!r}: expected 'float32' or 'float64'") from None


def resolve_device(name: str) -> str:
    """Check that ``name`` ('cpu', 'cuda', 'cuda:N') is a device here; return its Warp alias."""
    wp.init()
    if name == "cpu":
        return "cpu"
    if name.startswith("cuda"):
        if not wp.is_cuda_available():
            raise ConfigError(f"--device {name}: no CUDA device is available here (try --device cpu)")
        try:
            return wp.get_device(name).alias
        except (ValueError, RuntimeError):
            count = wp.get_cuda_device_count()
            raise ConfigError(f"--device {name}: no such device (this machine has {count} CUDA devices)") from None
    raise ConfigError(f"--device {name}: expected 'cpu', 'cuda' or 'cuda:N'")


def device_description(device: str) -> str:
    d = wp.get_device(device)
    return d.name if d.is_cuda else "CPU"
