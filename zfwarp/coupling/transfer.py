"""The fluid-structure coupling: spreading point forces to the MAC faces and interpolating face
velocities to the points with a regularized delta function, and the cell sorts the sorted
spreadings use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from zfwarp.config.device import RecordedLaunches
from zfwarp.config.errors import ConfigError
from zfwarp.fluid.grid import Grid
from zfwarp.kernels import binning, delta, interpolate, spread


def point_grid(grid: Grid, kernel: int) -> delta.PointGrid:
    """The grid as the transfer kernels see it: origin, 1 / h, the delta function, the sort's bins."""
    points = delta.PointGrid()
    points.origin = wp.vec3d(*grid.origin_cm)
    points.inv_h = wp.float64(1.0 / grid.h_cm)
    points.kernel = kernel
    points.bins = wp.vec3i(*(n + 2 * binning.BIN_PAD for n in grid.shape))
    return points


class IBCoupling:
    """Spreading and interpolation between points and the MAC faces of ``grid``.

    ``spreading``: ``atomic`` (one thread per point and component, 125 atomic adds with IB_5),
    ``chunked`` (the points sorted into cells each call, a chunk's contributions summed in registers:
    one atomic a face of the chunk's window) or ``gather`` (the sorted points, then one thread per
    run of faces of a column sums the points that reach them: no float atomics, float64 sums).

    On the CPU, atomic spreading and the interpolations without a sort run from each point's
    stencils stored once (``weigh``): one thread a point with its three components in step, the
    same sums in the same order as the kernels that evaluate the delta function, which the GPU
    keeps (its threads are (component, point) pairs)."""

    SPREADING = ("atomic", "chunked", "gather")

    def __init__(self, grid: Grid, kernel: str, device: str, spreading: str = "atomic"):
        if kernel not in delta.KERNEL_NAMES:
            raise ConfigError(f"delta kernel {kernel!r}: expected one of {', '.join(delta.KERNEL_NAMES)}")
        if spreading not in self.SPREADING:
            raise ConfigError(f"spreading {spreading!r}: expected one of {', '.join(self.SPREADING)}")
        self.grid = grid
        self.kernel_name = kernel
        self.spreading = spreading
        self.device = device
        self.point_grid = point_grid(grid, delta.KERNEL_NAMES[kernel])
        self.launches = RecordedLaunches(device)
        kinds = {"chunked": ChunkedSpreading, "gather": GatherSpreading}
        self.sorted_spreading = (kinds[spreading](grid, self.point_grid, device, self.launches)
                                 if spreading in kinds else None)
        self.weighted = spreading == "atomic" and not wp.get_device(device).is_cuda
        self._weights = {}

    def stencils(self, positions: wp.array) -> "PointSort | PointWeights | None":
        """What the spreading and the interpolation at ``positions`` can share: the sort of a sorted
        spreading, the stored stencils on the CPU (``weigh``), else None."""
        if self.sorted_spreading is not None:
            return self.sort(positions)
        return self.weigh(positions) if self.weighted else None

    def weigh(self, positions: wp.array) -> "PointWeights":
        """Each point's stencils (``delta.point_weights``), into arrays kept for the next call with
        as many points."""
        n = positions.shape[0]
        real = CellSort.REAL[positions.dtype]
        if (n, real) not in self._weights:
            self._weights[n, real] = PointWeights(wp.zeros((n, 3), dtype=wp.vec3i, device=self.device),
                                                  wp.zeros((n, 9, 5), dtype=real, device=self.device))
        weights = self._weights[n, real]
        self.launches.launch(delta.point_weights, n, [positions, self.point_grid, weights.starts, weights.weights])
        return weights

    def sort(self, positions: wp.array) -> "PointSort | None":
        """The points in cell order with their weights, for the sorted spreadings (None with
        ``atomic``): one sort serves the spreading and the interpolations at the same positions."""
        return None if self.sorted_spreading is None else self.sorted_spreading.cells.sort(positions)

    def spread(self, positions: wp.array, forces: wp.array, force_density,
               stencils: "PointSort | PointWeights | None" = None) -> None:
        """force_density (3 face arrays, dyn/cm^3) += sum_l F_l delta_h(x - X_l); ``stencils``: this
        coupling's ``stencils`` of the same positions (else it makes them itself)."""
        if self.sorted_spreading is not None:
            if positions.shape[0]:
                self.sorted_spreading.spread(stencils or self.sort(positions), forces, force_density)
            return
        if self.weighted:
            weights = stencils or self.weigh(positions)
            self.launches.launch(spread.spread_weighted, positions.shape[0],
                                 [weights.starts, weights.weights, forces, self.point_grid, *force_density])
            return
        self.launches.launch(spread.spread, (3, positions.shape[0]), [positions, forces, self.point_grid, *force_density])

    def interpolate(self, positions: wp.array, velocity, out: wp.array,
                    stencils: "PointSort | PointWeights | None" = None) -> None:
        """out_l = sum_x u(x) delta_h(x - X_l) h^3 for the 3 face arrays ``velocity``; with
        ``stencils`` (``stencils`` or ``sort`` of the same positions) from their weights, without
        evaluating the kernel again."""
        if isinstance(stencils, PointSort):
            self.launches.launch(interpolate.interpolate_sorted, (3, stencils.count),
                                 [stencils.weights, stencils.keys, stencils.order, self.point_grid, *velocity, out])
            return
        if self.weighted:
            weights = stencils or self.weigh(positions)
            self.launches.launch(interpolate.interpolate_weighted, positions.shape[0],
                                 [weights.starts, weights.weights, self.point_grid, *velocity, out])
            return
        self.launches.launch(interpolate.interpolate, (3, positions.shape[0]),
                             [positions, self.point_grid, *velocity, out])


@dataclass(frozen=True)
class PointWeights:
    """Each point's stencils (``IBCoupling.weigh``): the first face of each component's stencil
    (n, 3) and its x, y, z weights (n, 9, 5: row 3 a + axis)."""

    starts: wp.array
    weights: wp.array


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
    count: int


class CellSort:
    """The points sorted by cell, for the sorted spreadings: each point binned into the cell that
    holds it (a padding of binning.BIN_PAD cells around the grid, so every cell whose points reach a face
    has a bin; z fastest) with the bins' counts, a radix sort of (bin, point), and the points'
    weights in that order (``sorted_weights``: the windows of faces c - 2 .. c + 3 of their cell c).
    The bin arrays take 4 bytes a cell (of the padded grid), the point arrays 16 bytes and 57 words
    a point, made on the first call with a new count."""

    REAL = {wp.vec3f: wp.float32, wp.vec3d: wp.float64}

    def __init__(self, grid: Grid, points: delta.PointGrid, device: str, launches: RecordedLaunches):
        self.point_grid = points
        self.device = device
        self.launches = launches
        n_bins = int(np.prod([n + 2 * binning.BIN_PAD for n in grid.shape]))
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
                                             wp.zeros((3, n), dtype=real, device=self.device), n)
        sort = self._sorts[n, real]
        self.counts.zero_()
        self.launches.launch(binning.bin_points, n, [positions, self.point_grid, sort.keys, sort.order, self.counts])
        wp.utils.radix_sort_pairs(sort.keys, sort.order, n, end_bit=self.sort_bits)
        self.launches.launch(binning.sorted_weights, (3, n), [positions, sort.order, self.point_grid, sort.weights])
        return sort

    def set_values(self, sort: PointSort, forces: wp.array) -> None:
        """sort.values = F_a / h^3 of each point in cell order."""
        self.launches.launch(binning.sorted_values, (3, sort.count), [forces, sort.order, self.point_grid, sort.values])


class GatherSpreading:
    """Spreading by gathering: the points sorted by cell (``CellSort``), an exclusive scan of the
    cells' counts into offsets, and the gather."""

    # a thread's run of faces along z: on the GPU, enough threads for the card (104 x 104 x 256: 560k)
    # while the 5 cells below and above the run that each thread also visits stay a small overhead;
    # on the CPU, whose threads run one after another, the whole column
    FACES_PER_THREAD_CUDA = 16

    def __init__(self, grid: Grid, points: delta.PointGrid, device: str, launches: RecordedLaunches,
                 faces_per_thread: int | None = None):
        self.launches = launches
        self.cells = CellSort(grid, points, device, launches)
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
        self.launches.launch(spread.spread_gather, self.launch_dim,
                             [sort.weights, sort.values, self.offsets, self.cells.point_grid, self.faces_per_thread,
                              self.threads, self.y_first, *force_density],
                             faces_per_thread=self.faces_per_thread, threads=self.threads, y_first=self.y_first)


class ChunkedSpreading:
    """Atomic spreading with the contributions summed in registers first: the points sorted by cell
    (``CellSort``), then one thread per (chunk of spread.CHUNK sorted points, component, x face of their
    window) adds one atomic a nonzero face of its window (``spread_chunked``)."""

    def __init__(self, grid: Grid, points: delta.PointGrid, device: str, launches: RecordedLaunches):
        self.launches = launches
        self.cells = CellSort(grid, points, device, launches)

    def spread(self, sort: PointSort, forces: wp.array, force_density) -> None:
        self.cells.set_values(sort, forces)
        self.launches.launch(spread.spread_chunked, (-(-sort.count // spread.CHUNK), 3, 6),
                             [sort.weights, sort.values, sort.keys, sort.count, self.cells.point_grid, *force_density])
