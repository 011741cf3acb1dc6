"""The immersed-boundary method: Lagrangian structures on the device, the fluid-structure coupling
(spreading and interpolation with a chosen delta function) and the coupled time step.

Three parts, as in IBAMR: the force generator (``IBStructure.compute_forces``: links and targets),
the coupling (``IBCoupling``: spread and interpolate), and the integrator (``IBIntegrator``: the
explicit midpoint rule of the authors' IBAMR runs, or forward Euler).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from .config import option
from .device import RecordedLaunches, real_types
from .errors import ConfigError
from .fluid.solver import FluidSolver
from .grid import Grid
from .kernels import ib as ibk
from .valve.model import LAW_EXPONENTIAL, LAW_LINEAR  # the structure format's codes, re-exported

if (LAW_EXPONENTIAL, LAW_LINEAR) != (ibk.LAW_EXPONENTIAL, ibk.LAW_LINEAR):
    raise ImportError("the link-law codes of zfwarp.valve.model and zfwarp.kernels.ib differ")


@dataclass(frozen=True)
class IBConfig:
    """Scene block ``[ib]``: a Lagrangian structure immersed in the fluid."""

    model_file: str | None = option(None, doc="structure model (HDF5), as python -m zfwarp.build_valve writes "
                                    "it, relative paths from the working directory; without it, simulate "
                                    "builds the structure from the [valve] and [tube] blocks")
    delta: str = option("IB_5", doc="regularized delta function", choices=tuple(ibk.KERNEL_NAMES))
    scheme: str = option("midpoint", doc="coupled time step", choices=("midpoint", "euler"))
    spreading: str = option("atomic", doc="how forces are spread, all with the same weights: atomic adds per "
                            "point; chunked (the points sorted into cells, a chunk's contributions summed in "
                            "registers, then one atomic add a face); or gathering per face from the sorted "
                            "points (no atomics)", choices=("atomic", "chunked", "gather"))


def load_body(path: str | Path) -> LagrangianBody:
    """Read a structure model file; a missing or malformed file is a one-line ConfigError naming the
    array that is wrong and what was expected."""
    from .valve.model import load_h5

    path = Path(path)
    where = f"[ib] model_file = {str(path)!r}"
    if not path.is_file():
        raise ConfigError(f"{where}: no such file (python -m zfwarp.build_valve writes one)")
    try:
        body = LagrangianBody.from_model(load_h5(path))
    except (OSError, KeyError, TypeError, ValueError) as err:
        reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise ConfigError(f"{where}: not a zfwarp structure model ({reason})") from None
    # n points, m links, t targets: each count is set by the first array of its kind
    shapes = {"points_cm": ("n", 3), "link_ends": ("m", 2), "link_law": ("m",), "link_rest_length_cm": ("m",),
              "link_kappa_dyn": ("m",), "link_eta": ("m",), "target_point": ("t",),
              "target_stiffness_dyn_cm": ("t",), "target_position_cm": ("t", 3)}
    sizes = {}
    for name, shape in shapes.items():
        a = getattr(body, name)
        if a.dtype.kind not in "biuf" or a.ndim != len(shape) or a.shape[1:] != shape[1:]:
            dims = ", ".join(map(str, shape)) + ("," if len(shape) == 1 else "")
            raise ConfigError(f"{where}: {name} of shape {a.shape} and dtype {a.dtype}: expected numbers of "
                              f"shape ({dims})")
        if a.shape[0] != sizes.setdefault(shape[0], a.shape[0]):
            raise ConfigError(f"{where}: {name} has {a.shape[0]} rows: expected {shape[0]} = {sizes[shape[0]]}, "
                              f"as in the other arrays of shape ({shape[0]}, ...)")
    for name in ("link_ends", "target_point"):
        a = getattr(body, name)
        if a.size and (a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= sizes["n"]):
            raise ConfigError(f"{where}: {name}: expected integer indices of the {sizes['n']} points")
    if not np.isfinite(body.points_cm).all():
        raise ConfigError(f"{where}: points_cm: expected finite positions")
    return body


@dataclass
class LagrangianBody:
    """The part of a structure model the FSI needs (CGS). ``zfwarp.valve``'s StructureModel has
    the same fields; tests build small bodies (rings, cylinders, tubes) directly."""

    points_cm: np.ndarray                 # (n, 3)
    link_ends: np.ndarray                 # (m, 2) int
    link_law: np.ndarray                  # (m,) LAW_EXPONENTIAL or LAW_LINEAR
    link_rest_length_cm: np.ndarray       # (m,)
    link_kappa_dyn: np.ndarray            # (m,)
    link_eta: np.ndarray                  # (m,)
    target_point: np.ndarray              # (t,) int
    target_stiffness_dyn_cm: np.ndarray   # (t,)
    target_position_cm: np.ndarray        # (t, 3)

    @classmethod
    def from_model(cls, model) -> "LagrangianBody":
        """Take the FSI fields of any model that has them (e.g. zfwarp.valve's StructureModel)."""
        import dataclasses

        return cls(**{f.name: np.asarray(getattr(model, f.name)) for f in dataclasses.fields(cls)})


class IBStructure:
    """Device arrays of one Lagrangian body: positions, forces, and its links and targets."""

    def __init__(self, body: LagrangianBody, precision: str, device: str):
        self.device = device
        self.real, np_real = real_types(precision)
        self.vec = wp.vec3d if self.real == wp.float64 else wp.vec3f
        arr = lambda a, dtype: wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)  # noqa: E731
        n = len(body.points_cm)
        self.n_points = n
        self.positions = arr(body.points_cm.astype(np_real), self.vec)
        self.forces = wp.zeros(n, dtype=self.vec, device=device)
        self.link_ends = arr(body.link_ends.astype(np.int32), wp.vec2i)
        self.link_law = arr(body.link_law.astype(np.int32), wp.int32)
        self.link_rest = arr(body.link_rest_length_cm.astype(np_real), self.real)
        self.link_kappa = arr(body.link_kappa_dyn.astype(np_real), self.real)
        self.link_eta = arr(body.link_eta.astype(np_real), self.real)
        self.target_point = arr(body.target_point.astype(np.int32), wp.int32)
        self.target_stiffness = arr(body.target_stiffness_dyn_cm.astype(np_real), self.real)
        self.target_position = arr(np.asarray(body.target_position_cm, dtype=np_real).reshape(-1, 3), self.vec)
        self.launches = RecordedLaunches(device)

    def new_points(self) -> wp.array:
        return wp.zeros(self.n_points, dtype=self.vec, device=self.device)

    def compute_forces(self, positions: wp.array) -> wp.array:
        """Elastic force (dyn) on every point at ``positions``; returns ``self.forces``."""
        self.forces.zero_()
        if self.link_ends.shape[0]:
            self.launches.launch(ibk.link_forces, self.link_ends.shape[0],
                                 [positions, self.link_ends, self.link_law, self.link_rest, self.link_kappa,
                                  self.link_eta, self.forces])
        if self.target_point.shape[0]:
            self.launches.launch(ibk.target_forces, self.target_point.shape[0],
                                 [positions, self.target_point, self.target_stiffness, self.target_position,
                                  self.forces])
        return self.forces


class IBCoupling:
    """Spreading and interpolation between points and the MAC faces of ``grid``.

    ``spreading``: ``atomic`` (one thread per point and component, 125 atomic adds with IB_5),
    ``chunked`` (the points sorted into cells each call, a chunk's contributions summed in registers:
    one atomic a face of the chunk's window) or ``gather`` (the sorted points, then one thread per
    run of faces of a column sums the points that reach them: no float atomics, float64 sums)."""

    SPREADING = ("atomic", "chunked", "gather")

    def __init__(self, grid: Grid, kernel: str, device: str, spreading: str = "atomic"):
        if kernel not in ibk.KERNEL_NAMES:
            raise ConfigError(f"delta kernel {kernel!r}: expected one of {', '.join(ibk.KERNEL_NAMES)}")
        if spreading not in self.SPREADING:
            raise ConfigError(f"spreading {spreading!r}: expected one of {', '.join(self.SPREADING)}")
        self.grid = grid
        self.kernel_name = kernel
        self.kernel = ibk.KERNEL_NAMES[kernel]
        self.spreading = spreading
        self.device = device
        self.origin = wp.vec3d(*grid.origin_cm)
        self.inv_h = wp.float64(1.0 / grid.h_cm)
        self.launches = RecordedLaunches(device)
        kinds = {"chunked": ChunkedSpreading, "gather": GatherSpreading}
        self.sorted_spreading = (kinds[spreading](grid, self.kernel, device, self.launches)
                                 if spreading in kinds else None)

    def sort(self, positions: wp.array) -> "PointSort | None":
        """The points in cell order with their weights, for the sorted spreadings (None with
        ``atomic``): one sort serves the spreading and the interpolations at the same positions."""
        return None if self.sorted_spreading is None else self.sorted_spreading.cells.sort(positions)

    def spread(self, positions: wp.array, forces: wp.array, force_density, sort: "PointSort | None" = None) -> None:
        """force_density (3 face arrays, dyn/cm^3) += sum_l F_l delta_h(x - X_l); ``sort``: this
        coupling's sort of the same positions (else a sorted spreading sorts them itself)."""
        if self.sorted_spreading is not None:
            if positions.shape[0]:
                self.sorted_spreading.spread(sort or self.sort(positions), forces, force_density)
            return
        self.launches.launch(ibk.spread, (3, positions.shape[0]),
                             [positions, forces, self.origin, self.inv_h, self.kernel, *force_density])

    def interpolate(self, positions: wp.array, velocity, out: wp.array, sort: "PointSort | None" = None) -> None:
        """out_l = sum_x u(x) delta_h(x - X_l) h^3 for the 3 face arrays ``velocity``; with ``sort``
        (of the same positions) from its weights, without evaluating the kernel again."""
        if sort is not None:
            self.launches.launch(ibk.interpolate_sorted, (3, sort.count),
                                 [sort.weights, sort.keys, sort.order, sort.bins, *velocity, out])
            return
        self.launches.launch(ibk.interpolate, (3, positions.shape[0]),
                             [positions, self.origin, self.inv_h, self.kernel, *velocity, out])


@dataclass(frozen=True)
class PointSort:
    """One position array's points in cell order (``CellSort.sort``): the sorted bins (``keys``, the
    first ``count`` entries), the point at each sorted place (``order``), the weights in their cells'
    windows (3, 18, count: the points contiguous, so that a warp's stores coalesce) and, once a
    spreading has set them, F_a / h^3 in that order (3, count)."""

    keys: wp.array
    order: wp.array
    weights: wp.array
    values: wp.array
    bins: wp.vec3i
    count: int


class CellSort:
    """The points sorted by cell, for the sorted spreadings: each point binned into the cell that
    holds it (a padding of ibk.BIN_PAD cells around the grid, so every cell whose points reach a face
    has a bin; z fastest) with the bins' counts, a radix sort of (bin, point), and the points'
    weights in that order (``sorted_weights``: the windows of faces c - 2 .. c + 3 of their cell c).
    The bin arrays take 4 bytes a cell (of the padded grid), the point arrays 16 bytes and 57 words
    a point, made on the first call with a new count."""

    REAL = {wp.vec3f: wp.float32, wp.vec3d: wp.float64}

    def __init__(self, grid: Grid, kernel: int, device: str, launches: RecordedLaunches):
        self.kernel = kernel
        self.device = device
        self.origin = wp.vec3d(*grid.origin_cm)
        self.inv_h = wp.float64(1.0 / grid.h_cm)
        self.launches = launches
        self.bins = wp.vec3i(*(n + 2 * ibk.BIN_PAD for n in grid.shape))
        n_bins = int(np.prod([n + 2 * ibk.BIN_PAD for n in grid.shape]))
        self.sort_bits = n_bins.bit_length()  # the keys run to n_bins (the discard bin)
        self.counts = wp.zeros(n_bins + 1, dtype=wp.int32, device=device)
        self._sorts = {}

    def sort(self, positions: wp.array) -> PointSort:
        """Bins, counts, sort and the weights in cell order (into arrays kept for the next call)."""
        n = positions.shape[0]
        real = self.REAL[positions.dtype]
        if (n, real) not in self._sorts:
            self._sorts[n, real] = PointSort(wp.zeros(2 * n, dtype=wp.int32, device=self.device),  # radix sort: 2n
                                             wp.zeros(2 * n, dtype=wp.int32, device=self.device),
                                             wp.zeros((3, 18, n), dtype=real, device=self.device),
                                             wp.zeros((3, n), dtype=real, device=self.device), self.bins, n)
        sort = self._sorts[n, real]
        self.counts.zero_()
        self.launches.launch(ibk.bin_points, n, [positions, self.origin, self.inv_h, self.bins, sort.keys, sort.order,
                                                 self.counts])
        wp.utils.radix_sort_pairs(sort.keys, sort.order, n, end_bit=self.sort_bits)
        self.launches.launch(ibk.sorted_weights, (3, n), [positions, sort.order, self.origin, self.inv_h,
                                                          self.kernel, sort.weights])
        return sort

    def set_values(self, sort: PointSort, forces: wp.array) -> None:
        """sort.values = F_a / h^3 of each point in cell order."""
        self.launches.launch(ibk.sorted_values, (3, sort.count),
                             [forces, sort.order, self.inv_h * self.inv_h * self.inv_h, sort.values])


class GatherSpreading:
    """Spreading by gathering: the points sorted by cell (``CellSort``), an exclusive scan of the
    cells' counts into offsets, and the gather."""

    # a thread's run of faces along z: on the GPU, enough threads for the card (104 x 104 x 256: 560k)
    # while the 5 cells below and above the run that each thread also visits stay a small overhead;
    # on the CPU, whose threads run one after another, the whole column
    FACES_PER_THREAD_CUDA = 16

    def __init__(self, grid: Grid, kernel: int, device: str, launches: RecordedLaunches,
                 faces_per_thread: int | None = None):
        self.kernel = kernel
        self.launches = launches
        self.cells = CellSort(grid, kernel, device, launches)
        self.offsets = wp.zeros_like(self.cells.counts)
        self._faces = [n + 1 for n in grid.shape]  # the largest face array along each axis
        if faces_per_thread is None:
            faces_per_thread = self.FACES_PER_THREAD_CUDA if wp.get_device(device).is_cuda else self._faces[2]
        self.set_faces_per_thread(faces_per_thread)

    def set_faces_per_thread(self, faces: int, y_first: bool = False) -> None:
        """A thread's run of faces along z, and whether consecutive threads take the same run of the
        columns along y (True) or the runs of one column (False, the default)."""
        self.faces_per_thread = int(faces)
        self.y_first = int(bool(y_first))
        self.threads = wp.vec3i(self._faces[0], self._faces[1], -(-self._faces[2] // self.faces_per_thread))
        self.launch_dim = (3, self._faces[0] * self._faces[1] * int(self.threads[2]))

    def spread(self, sort: PointSort, forces: wp.array, force_density) -> None:
        self.cells.set_values(sort, forces)
        wp.utils.array_scan(self.cells.counts, self.offsets, inclusive=False)
        # the run length and order are set by name at every launch: two run lengths can share a launch
        # size (and so a recorded launch)
        self.launches.launch(ibk.spread_gather, self.launch_dim,
                             [sort.weights, sort.values, self.offsets, sort.bins, self.kernel, self.faces_per_thread,
                              self.threads, self.y_first, *force_density],
                             faces_per_thread=self.faces_per_thread, threads=self.threads, y_first=self.y_first)


class ChunkedSpreading:
    """Atomic spreading with the contributions summed in registers first: the points sorted by cell
    (``CellSort``), then one thread per (chunk of ibk.CHUNK sorted points, component, x face of their
    window) adds one atomic a nonzero face of its window (``spread_chunked``)."""

    def __init__(self, grid: Grid, kernel: int, device: str, launches: RecordedLaunches):
        self.launches = launches
        self.cells = CellSort(grid, kernel, device, launches)

    def spread(self, sort: PointSort, forces: wp.array, force_density) -> None:
        self.cells.set_values(sort, forces)
        self.launches.launch(ibk.spread_chunked, (-(-sort.count // ibk.CHUNK), 3, 6),
                             [sort.weights, sort.values, sort.keys, sort.count, sort.bins, *force_density])


class IBIntegrator:
    """The coupled step. ``midpoint`` (IBAMR's explicit midpoint rule, the default):

        X^{n+1/2} = X^n + dt/2 J(X^n) u^n
        f = S(X^{n+1/2}) F(X^{n+1/2});  fluid step u^n -> u^{n+1} with f
        X^{n+1} = X^n + dt J(X^{n+1/2}) (u^n + u^{n+1}) / 2

    J is linear, so the last line takes one interpolation of the step's mean velocity, which the
    projection leaves (``FluidSolver.keep_step_mean_velocity``), rather than one of u^n and one of
    u^{n+1}. ``euler`` (forward Euler): f = S(X^n) F(X^n); fluid step; X^{n+1} = X^n + dt J(X^n) u^{n+1}.
    """

    SCHEMES = ("midpoint", "euler")

    def __init__(self, fluid: FluidSolver, structure: IBStructure, coupling: IBCoupling, scheme: str = "midpoint"):
        if scheme not in self.SCHEMES:
            raise ConfigError(f"time stepping scheme {scheme!r}: expected one of {', '.join(self.SCHEMES)}")
        self.fluid = fluid
        self.structure = structure
        self.coupling = coupling
        self.scheme = scheme
        self._half = structure.new_points()
        self._u_start = structure.new_points()  # J(X^n) u^n (midpoint)
        self._u_step = structure.new_points()  # the velocity the points move with over the step
        # the face velocity the points move with: the step's mean (midpoint) or u^{n+1} (Euler)
        self._velocity_moved = (fluid.keep_step_mean_velocity() if scheme == "midpoint" else fluid.state.velocity)
        self.time_s = 0.0

    @property
    def positions(self) -> wp.array:
        return self.structure.positions

    def step(self, dt_s: float, p_lo_dyn_cm2: float, p_hi_dyn_cm2: float) -> int:
        """One coupled step; returns the pressure solve's CG iterations."""
        self.fluid.set_lumen_pressures(p_lo_dyn_cm2, p_hi_dyn_cm2)
        self.enqueue_step(dt_s)
        self.account_step(dt_s)
        return self.fluid.poisson.finish()

    def enqueue_step(self, dt_s: float) -> None:
        """The device work of a coupled step (as ``FluidSolver.enqueue_step``: capturable)."""
        s, c, fluid = self.structure, self.coupling, self.fluid
        r = s.real
        x = s.positions
        fluid.zero_force()
        where = x
        if self.scheme == "midpoint":
            c.interpolate(x, fluid.state.velocity, self._u_start)
            s.launches.launch(ibk.axpy_points, s.n_points, [x, self._u_start, r(0.5 * dt_s), self._half],
                              a=r(0.5 * dt_s))
            where = self._half
        sort = c.sort(where) if s.n_points else None  # for a sorted spreading: its weights serve J too
        c.spread(where, s.compute_forces(where), fluid.state.force, sort)
        fluid.enqueue_step(dt_s)
        c.interpolate(where, self._velocity_moved, self._u_step, sort)
        s.launches.launch(ibk.axpy_points, s.n_points, [x, self._u_step, r(dt_s), x], a=r(dt_s))

    def account_step(self, dt_s: float) -> None:
        self.fluid.account_step(dt_s)
        self.time_s += dt_s

    def checkpoint_arrays(self) -> dict[str, wp.array]:
        """The device arrays a restart restores (the scalar is ``time_s``): the points' positions; the
        other point arrays are recomputed from them each step."""
        return {"positions": self.structure.positions}

    def positions_numpy(self) -> np.ndarray:
        return self.structure.positions.numpy().astype(np.float64)

    def point_velocity_numpy(self) -> np.ndarray:
        """The velocity (cm/s) the points moved with in the last step."""
        return self._u_step.numpy().astype(np.float64)
