"""The cell-grid neighbour search returns exactly the brute-force neighbour sets, on every backend."""

import numpy as np
import pytest
import taichi as ti
from conftest import QUICK_ON_CPU

from taichi_sph.sph.neighbours import NeighbourGrid, exclusive_scan

FLUID, RETIRED = 0, -1


def grid_neighbours(positions: np.ndarray, tags: np.ndarray, lower, upper, support, reach, max_nb=128):
    """Neighbour sets found through the grid, as {i: set(j)} in input numbering."""
    n, dim = positions.shape
    grid = NeighbourGrid(lower, upper, support, n, reach=reach)
    x = ti.Vector.field(dim, ti.f32, n)
    tag = ti.field(ti.i32, n)
    key = ti.field(ti.i32, n)
    xs = ti.Vector.field(dim, ti.f32, n)
    found = ti.field(ti.i32, (n, max_nb))
    count = ti.field(ti.i32, n)
    x.from_numpy(positions.astype(np.float32))
    tag.from_numpy(tags.astype(np.int32))
    key.from_numpy(np.arange(n, dtype=np.int32))
    support2 = support * support

    @ti.kernel
    def build():
        grid.build(x, tag, RETIRED, key, n)

    @ti.kernel
    def search():
        for k in range(n):
            xs[k] = x[grid.sorted_id[k]]
        for k in range(n):
            i = grid.sorted_id[k]
            if tag[i] != RETIRED:
                c = 0  # a local counter: this thread alone owns row i
                base = grid.cell_coord(xs[k])
                for row in range(grid.n_rows):
                    span = grid.row_range(base, row)
                    for s in range(span[0], span[1]):
                        d = xs[k] - xs[s]
                        if d.dot(d) < support2 and s != k:
                            if c < max_nb:
                                found[i, c] = grid.sorted_id[s]
                            c += 1
                count[i] = c

    build()
    search()
    counts = count.to_numpy()
    assert counts.max() < max_nb
    lists = found.to_numpy()
    return {i: set(lists[i, : counts[i]].tolist()) for i in range(n)}, grid


def brute_force(positions, tags, support):
    p = positions.astype(np.float32).astype(np.float64)
    d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
    active = tags != RETIRED
    near = (d2 < support ** 2) & active[:, None] & active[None, :]
    np.fill_diagonal(near, False)
    ambiguous = np.abs(np.sqrt(d2) - support) < 1e-5 * support
    return {i: set(np.flatnonzero(near[i]).tolist()) for i in range(len(p))}, ambiguous


def cloud(dim, rng, support, lower, upper, n_random=700):
    """Random points plus points exactly on cell edges, on the domain bounds and just outside."""
    lower, upper = np.array(lower), np.array(upper)
    pts = [rng.uniform(lower, upper, size=(n_random, dim))]
    cell = support / 2
    edges = lower + cell * rng.integers(0, int((upper - lower).min() / cell), size=(150, dim))
    pts.append(edges)
    pts.append(np.array([lower, upper, lower - 0.3 * support, upper + 0.3 * support]))
    # pairs straddling a cell edge at distance just under the support
    base = lower + cell * 3
    pts.append(np.array([base, base + np.eye(dim)[0] * 0.999 * support]))
    return np.concatenate(pts)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("arch", QUICK_ON_CPU, indirect=True)
def test_neighbour_sets_equal_brute_force(arch, dim, reach):
    rng = np.random.default_rng(7 + dim + reach)
    support = 0.1
    lower, upper = (-support,) * dim, (1.0,) * (dim - 1) + (0.6,)
    pos = cloud(dim, rng, support, lower, upper, n_random=700 if dim == 2 else 1200)
    tags = np.zeros(len(pos), dtype=np.int32)
    tags[rng.choice(len(pos), 20, replace=False)] = RETIRED  # retired particles are nobody's neighbour
    got, grid = grid_neighbours(pos, tags, lower, upper, support, reach)
    want, ambiguous = brute_force(pos, tags, support)
    mismatches = 0
    for i in range(len(pos)):
        diff = got[i] ^ want[i]
        diff = {j for j in diff if not ambiguous[i, j]}
        mismatches += len(diff)
    assert mismatches == 0
    assert sum(len(s) for s in want.values()) > 5 * len(pos)  # the test exercises real neighbourhoods


@pytest.mark.quick
def test_cells_hold_particles_in_key_order(cpu):
    """Within a cell, particles come in key order whatever the thread schedule (reproducibility)."""
    rng = np.random.default_rng(3)
    n = 3000
    pos = rng.uniform(0, 1, size=(n, 2)).astype(np.float32)
    grid = NeighbourGrid((0.0, 0.0), (1.0, 1.0), 0.2, n, reach=2)
    x = ti.Vector.field(2, ti.f32, n)
    tag = ti.field(ti.i32, n)
    key = ti.field(ti.i32, n)
    x.from_numpy(pos)
    keys = rng.permutation(n).astype(np.int32)
    key.from_numpy(keys)

    @ti.kernel
    def build():
        grid.build(x, tag, RETIRED, key, n)

    build()
    order = grid.sorted_id.to_numpy()
    starts = grid.cell_start.to_numpy()
    assert sorted(order.tolist()) == list(range(n))
    for c in range(grid.n_cells):
        ids = order[starts[c]:starts[c + 1]]
        assert np.all(np.diff(keys[ids]) > 0)


@pytest.mark.parametrize("n", [1, 63, 64, 1000, 4097])
@pytest.mark.parametrize("arch", QUICK_ON_CPU, indirect=True)
def test_exclusive_scan(arch, n):
    block = 64
    counts = ti.field(ti.i32, n)
    starts = ti.field(ti.i32, n + 1)
    sums = ti.field(ti.i32, (n + block - 1) // block)
    values = np.random.default_rng(n).integers(0, 9, size=n).astype(np.int32)
    counts.from_numpy(values)

    @ti.kernel
    def scan():
        exclusive_scan(counts, starts, sums, n, block)

    scan()
    expected = np.concatenate([[0], np.cumsum(values)])
    np.testing.assert_array_equal(starts.to_numpy(), expected)
