"""The spreadings that sort the points by cell (chunked, gather) against the atomic reference: the
same sums of the same weights, in other orders."""

import numpy as np
import pytest
import warp as wp

from zfwarp.config.parse import ConfigError, parse_section
from zfwarp.coupling.config import IBConfig
from zfwarp.coupling.transfer import IBCoupling
from zfwarp.fluid.grid import Grid

# odd sizes, so that a mix-up of the axes' bin counts or face shapes shows
GRID = Grid((9, 7, 11), 1.0e-3, (-4.5e-3, -3.5e-3, 0.0))
KERNELS = ("IB_4", "IB_5", "BSPLINE_3")
SORTED = ("chunked", "gather")


def _points(rng, n):
    """Random points over the grid and 4 cells beyond each wall (where the atomic kernel drops faces
    and the bins end), and points exactly on face and cell positions, where floor() decides the cell."""
    cells = np.array(GRID.shape)
    anywhere = -4 + rng.random((n, 3)) * (cells + 8)
    on_lattice = rng.integers(-4, cells + 4, (n // 4, 3)) + 0.5 * rng.integers(0, 2, (n // 4, 3))
    return np.array(GRID.origin_cm) + np.concatenate([anywhere, on_lattice]) * GRID.h_cm


def _spread(mode, kernel, precision, points, forces, device, start=None, faces_per_thread=None):
    real, vec = (wp.float64, wp.vec3d) if precision == "float64" else (wp.float32, wp.vec3f)
    coupling = IBCoupling(GRID, kernel, device, spreading=mode)
    if faces_per_thread:
        coupling.sorted_spreading.set_faces_per_thread(*faces_per_thread)
    field = [wp.array(start[a] if start else np.zeros(GRID.face_shape(a)), dtype=real, device=device)
             for a in range(3)]
    coupling.spread(wp.array(points, dtype=vec, device=device), wp.array(forces, dtype=vec, device=device), field)
    return coupling, [f.numpy().astype(np.float64) for f in field]


@pytest.mark.parametrize("precision, rtol", [("float64", 1e-12), ("float32", 1e-6)])
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("mode", SORTED)
def test_sorted_spread_equals_the_atomic_spread(device, mode, kernel, precision, rtol):
    rng = np.random.default_rng(21)
    points = _points(rng, 400)
    forces = rng.standard_normal(points.shape)
    # onto a field that already holds a force: both add to it
    start = [rng.standard_normal(GRID.face_shape(a)) * 1e8 for a in range(3)]
    _, atomic = _spread("atomic", kernel, precision, points, forces, device, start)
    _, other = _spread(mode, kernel, precision, points, forces, device, start)
    for a in range(3):
        spread_part = atomic[a] - start[a]
        assert np.count_nonzero(spread_part) > 0.1 * spread_part.size  # the points reach most faces
        scale = np.abs(spread_part).max()
        assert np.abs(other[a] - atomic[a]).max() <= rtol * scale, (a, np.abs(other[a] - atomic[a]).max() / scale)


@pytest.mark.parametrize("precision, rtol", [("float64", 1e-12), ("float32", 1e-6)])
def test_chunked_spread_of_crowded_columns_equals_the_atomic_spread(device, precision, rtol):
    """Points crowded into a few columns of cells, as on the tube's wall: a chunk's window holds
    several points at several z offsets, fills up along z (a new window), and chunks end inside a
    cell and inside a column; with the discard bin's points at the end of the order."""
    from zfwarp.kernels import spread as spread_kernels

    rng = np.random.default_rng(4)
    columns = np.array([[2, 3], [2, 4], [6, 1], [0, 0], [8, 6], [4, 4]])
    per_column = spread_kernels.CHUNK - 7
    cells = np.concatenate([np.column_stack([np.repeat(c[None], per_column, 0),
                                             rng.integers(-2, GRID.shape[2] + 2, per_column)]) for c in columns]
                           + [[[5, 2, -2], [5, 2, 4], [5, 2, 10]]])  # a sparse column: steps of 6 cells
    inside = np.array(GRID.origin_cm) + (cells + rng.random(cells.shape)) * GRID.h_cm
    far = np.array(GRID.origin_cm) + np.array([[-6.0, 1.5, 2.5], [1.5, 40.0, 2.5]]) * GRID.h_cm  # discarded
    points = np.concatenate([inside, far])
    forces = rng.standard_normal(points.shape)
    _, atomic = _spread("atomic", "IB_5", precision, points, forces, device)
    _, chunked = _spread("chunked", "IB_5", precision, points, forces, device)
    # the scene exercises what it should: in the sorted order (cells, z fastest), chunks whose window
    # slides up a column over more cells than a window spans, steps of 6 cells or more (a new
    # window), and cells of several points
    key = np.sort((cells[:, 0] * 100 + cells[:, 1]) * 100 + cells[:, 2])
    chunks = [key[q:q + spread_kernels.CHUNK] for q in range(0, len(key), spread_kernels.CHUNK)]
    spans = [max(np.ptp(c[c // 100 == column]) for column in np.unique(c // 100)) for c in chunks]
    assert sum(span > 6 for span in spans) >= 2
    steps = np.concatenate([np.diff(c[c // 100 == column]) for c in chunks for column in np.unique(c // 100)])
    assert np.count_nonzero(steps >= 6) >= 2 and np.count_nonzero((steps > 0) & (steps < 6)) > 10
    assert np.count_nonzero(np.diff(key) == 0) > len(key) // 4
    for a in range(3):
        scale = np.abs(atomic[a]).max()
        assert np.abs(chunked[a] - atomic[a]).max() <= rtol * scale


@pytest.mark.parametrize("faces_per_thread, y_first", [(1, False), (3, False), (16, False), (3, True)])
def test_gather_spread_in_runs_of_faces_equals_the_atomic_spread(device, faces_per_thread, y_first):
    """The GPU's runs of faces along z (the CPU's default is the whole column): a run's first and last
    faces take points from the cells below and above it; and either order of the threads."""
    rng = np.random.default_rng(8)
    points = _points(rng, 300)
    forces = rng.standard_normal(points.shape)
    _, atomic = _spread("atomic", "IB_5", "float64", points, forces, device)
    _, gather = _spread("gather", "IB_5", "float64", points, forces, device, faces_per_thread=(faces_per_thread,
                                                                                              y_first))
    for a in range(3):
        assert np.abs(gather[a] - atomic[a]).max() <= 1e-12 * np.abs(atomic[a]).max()


@pytest.mark.parametrize("mode", SORTED)
def test_sorted_spreading_resorts_moved_points_each_call(device, mode):
    """The bins and stencils are rebuilt from the positions of each call (they move every step)."""
    rng = np.random.default_rng(5)
    real, vec = wp.float64, wp.vec3d
    coupling = IBCoupling(GRID, "IB_5", device, spreading=mode)
    x = wp.zeros(300, dtype=vec, device=device)
    forces = wp.array(rng.standard_normal((300, 3)), dtype=vec, device=device)
    field = [wp.zeros(GRID.face_shape(a), dtype=real, device=device) for a in range(3)]
    for _ in range(2):
        points = _points(rng, 240)
        x.assign(points)
        for f in field:
            f.zero_()
        coupling.spread(x, forces, field)
        _, atomic = _spread("atomic", "IB_5", "float64", points, forces.numpy(), device)
        for a in range(3):
            assert np.abs(field[a].numpy() - atomic[a]).max() <= 1e-12 * np.abs(atomic[a]).max()


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("mode", SORTED)
def test_sorted_spread_is_the_adjoint_of_interpolation(device, mode, kernel):
    """<S F, u> h^3 = <F, J u>, with S sorted (chunked or by gathering) and J the interpolation kernel."""
    rng = np.random.default_rng(3)
    points = _points(rng, 200)
    forces = rng.standard_normal(points.shape)
    coupling, f = _spread(mode, kernel, "float64", points, forces, device)
    u_np = [rng.standard_normal(GRID.face_shape(a)) for a in range(3)]
    U = wp.zeros(len(points), dtype=wp.vec3d, device=device)
    coupling.interpolate(wp.array(points, dtype=wp.vec3d, device=device),
                         [wp.array(q, dtype=wp.float64, device=device) for q in u_np], U)
    lhs = sum(float(np.sum(fa * ua)) for fa, ua in zip(f, u_np)) * GRID.h_cm ** 3
    rhs = float(np.sum(forces * U.numpy()))
    assert abs(lhs - rhs) <= 1e-12 * abs(rhs)


@pytest.mark.parametrize("precision, rtol", [("float64", 1e-14), ("float32", 1e-6)])
@pytest.mark.parametrize("kernel", KERNELS)
def test_interpolation_from_a_sort_equals_the_direct_interpolation(device, kernel, precision, rtol):
    """J u from the weights a sorted spreading stored (``IBCoupling.sort``) against ``interpolate``,
    which evaluates the kernel itself: the same terms in the same order with the same weights
    (rounded to the field's precision in both), for points everywhere, on the lattice and beyond the
    walls (the discard bin's are 0). The same bits on the CPU; ``rtol`` on CUDA, whose compiler may
    contract the two kernels' multiply-adds differently."""
    real, vec = (wp.float64, wp.vec3d) if precision == "float64" else (wp.float32, wp.vec3f)
    rng = np.random.default_rng(12)
    points = _points(rng, 300)
    coupling = IBCoupling(GRID, kernel, device, spreading="chunked")
    x = wp.array(points, dtype=vec, device=device)
    u = [wp.array(rng.standard_normal(GRID.face_shape(a)), dtype=real, device=device) for a in range(3)]
    direct, from_sort = (wp.zeros(len(points), dtype=vec, device=device) for _ in range(2))
    coupling.interpolate(x, u, direct)
    coupling.interpolate(x, u, from_sort, coupling.sort(x))
    direct, from_sort = direct.numpy().astype(np.float64), from_sort.numpy().astype(np.float64)
    assert np.count_nonzero(direct == 0.0) > 10  # points whose support misses the grid
    if wp.get_device(device).is_cpu:
        rtol = 0.0
    assert np.abs(from_sort - direct).max() <= rtol * np.abs(direct).max()


def test_spreading_option():
    assert parse_section(IBConfig, {"spreading": "gather"}, "<test>").spreading == "gather"
    assert parse_section(IBConfig, {"spreading": "chunked"}, "<test>").spreading == "chunked"
    assert parse_section(IBConfig, {}, "<test>").spreading == "atomic"
    with pytest.raises(ConfigError, match="spreading"):
        parse_section(IBConfig, {"spreading": "scatter"}, "<test>")
    with pytest.raises(ConfigError, match="spreading 'scatter'"):
        IBCoupling(GRID, "IB_5", "cpu", spreading="scatter")


def test_a_coupled_run_with_sorted_spreading_follows_the_atomic_one(tmp_path):
    """The scene option reaches the coupling: a stretched ring of linked points pulls the fluid for a
    few steps; positions and velocities agree to rounding (float64)."""
    from test_stability import _ring_simulation

    results = {}
    for mode in ("atomic", *SORTED):
        simulation = _ring_simulation(tmp_path, spreading=mode, rtol=1e-12)
        assert simulation.integrator.coupling.spreading == mode
        points = simulation.positions_numpy()
        for _ in range(4):
            simulation.step()
        results[mode] = (simulation.positions_numpy(), simulation.point_velocities_numpy())
    moved = np.abs(results["atomic"][0] - points).max()
    assert moved > 0
    speed = np.abs(results["atomic"][1]).max()
    for mode in SORTED:
        assert np.abs(results[mode][0] - results["atomic"][0]).max() <= 1e-9 * moved
        assert np.abs(results[mode][1] - results["atomic"][1]).max() <= 1e-9 * speed
