"""Devices and precisions: the one place that turns user words into Warp objects.

Importing it initialises Warp (every module that uses Warp's runtime imports it), without the line
Warp's native library writes to stderr where no CUDA driver is installed: there the CPU is the
device and the line is noise; ``--device cuda`` still fails with its own one-line error.
"""

from __future__ import annotations

import os
import sys
import tempfile

import numpy as np
import warp as wp

from zfwarp.kernels import overloads  # noqa: F401  (sets Warp options before Warp starts)
from zfwarp.config.errors import ConfigError

#: how the line starts that Warp's native library prints (to file descriptor 2) where libcuda cannot be loaded
NO_DRIVER_LINE = b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def init_warp() -> None:
    """``wp.init()`` with its native writes to stderr caught, and written back except the no-driver
    line (Warp has no setting for it: a C fprintf at library load, before any option is read)."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to guard (a detached process)
        wp.init()
        return
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            wp.init()
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            kept = [line for line in caught.read().splitlines(keepends=True) if not line.startswith(NO_DRIVER_LINE)]
            if kept:
                os.write(2, b"".join(kept))


init_warp()

_REAL = {"float32": (wp.float32, np.float32), "float64": (wp.float64, np.float64)}


def real_types(precision: str):
    """(Warp scalar type, numpy dtype) for 'float32' or 'float64'."""
    try:
        return _REAL[precision]
    except KeyError:
        raise ConfigError(f"precision = {precision!r}: expected 'float32' or 'float64'") from None


def resolve_device(name: str) -> str:
    """Check that ``name`` ('auto', 'cpu', 'cuda', 'cuda:N') is a device here; return its Warp alias
    ('auto': the first CUDA device where there is one, else the CPU)."""
    if name == "auto":
        return wp.get_device("cuda").alias if wp.is_cuda_available() else "cpu"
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
    raise ConfigError(f"--device {name}: expected 'auto', 'cpu', 'cuda' or 'cuda:N'")


def device_description(device: str) -> str:
    d = wp.get_device(device)
    return d.name if d.is_cuda else "CPU"


def _version_text(version: tuple[int, int] | None) -> str | None:
    return None if version is None else ".".join(str(n) for n in version)


def cuda_versions() -> dict:
    """``driver``: the CUDA version the installed driver supports (None: no driver here);
    ``toolkit``: the CUDA toolkit Warp's library was built with (None: a build without CUDA)."""
    return {"driver": _version_text(wp.get_cuda_driver_version()),
            "toolkit": _version_text(wp.get_cuda_toolkit_version())}


def _host_memory_bytes() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # not a POSIX host
        return None


def devices() -> list[dict]:
    """Each device Warp sees: ``alias``, ``name``, ``memory_bytes`` (the host's memory for the CPU)
    and, for CUDA, ``compute_capability`` ("9.0") and ``multiprocessors``."""
    found = []
    for d in wp.get_devices():
        if d.is_cuda:
            found.append({"alias": d.alias, "name": d.name, "memory_bytes": int(d.total_memory),
                          "compute_capability": f"{d.arch // 10}.{d.arch % 10}", "multiprocessors": d.sm_count})
        else:
            found.append({"alias": d.alias, "name": d.name, "memory_bytes": _host_memory_bytes()})
    return found


class RecordedLaunches:
    """Launches recorded the first time they are made with a given set of arrays, then replayed.

    A replay skips Warp's per-launch overload resolution and argument packing: measured on the CPU
    (cProfile of the default scene) about 0.18 ms a generic launch, 6 us a replayed one. The key is
    the kernel and the identity of its array arguments, so the arrays must live as long as this;
    scalar arguments are set by name on every call.
    """

    def __init__(self, device: str):
        self.device = device
        self._commands = {}

    def launch(self, kernel, dim, inputs: list, **scalars) -> None:
        key = (kernel.key, dim, tuple(id(a) for a in inputs if isinstance(a, wp.array)))
        command = self._commands.get(key)
        if command is None:
            command = wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, record_cmd=True)
            self._commands[key] = command
        for name, value in scalars.items():
            command.set_param_by_name(name, value)
        command.launch()


class HostValues:
    """A few host numbers written into a small device array every step without waiting for the
    device: on the CPU straight into its memory; on CUDA through a ring of pinned host slots, each
    copied asynchronously and reused only once its copy has run (an event per slot), so the host can
    run up to ``slots`` steps ahead of the device."""

    def __init__(self, dest: wp.array, slots: int = 8):
        self.dest = dest
        self.is_cuda = dest.device.is_cuda
        if not self.is_cuda:
            self._view = dest.numpy()  # the array's own memory
            return
        n = dest.shape[0]
        self._host = wp.zeros(slots * n, dtype=dest.dtype, device="cpu", pinned=True)
        self._host_view = self._host.numpy().reshape(slots, n)
        self._events = [wp.Event(dest.device) for _ in range(slots)]
        self._recorded = [False] * slots
        self._slot = 0
        self._stream = wp.get_stream(dest.device)

    def write(self, values) -> None:
        if not self.is_cuda:
            self._view[:] = values
            return
        slot = self._slot
        if self._recorded[slot]:
            wp.synchronize_event(self._events[slot])
        n = self.dest.shape[0]
        self._host_view[slot] = values
        wp.copy(self.dest, self._host, src_offset=slot * n, count=n)
        self._stream.record_event(self._events[slot])
        self._recorded[slot] = True
        self._slot = (slot + 1) % len(self._events)


class DeviceReadback:
    """A small device array the host reads and clears every step (the solve log, the flux sums):
    on the CPU through its own memory, a view made once (with ``numpy()`` and ``zero_()`` instead,
    the host's accounting of a captured step took 0.10-0.12 ms in the run loop, with the view
    0.04); on CUDA by a copy and a memset."""

    def __init__(self, array: wp.array):
        self.array = array
        self._view = None if array.device.is_cuda else array.numpy()

    def read(self) -> np.ndarray:
        """A host copy of the values now."""
        return self.array.numpy() if self._view is None else self._view.copy()

    def clear(self) -> None:
        if self._view is None:
            self.array.zero_()
        else:
            self._view.fill(0)


def host_float64(arrays: dict[str, wp.array]) -> dict[str, np.ndarray]:
    """Float64 host copies of named device arrays."""
    return {name: a.numpy().astype(np.float64) for name, a in arrays.items()}
