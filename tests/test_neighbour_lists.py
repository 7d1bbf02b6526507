"""Verlet neighbour lists: between builds they hold every pair within 2h, on every backend.

The lists are built with a skin and kept while the particles and the plate move less than
it allows (grid.NeighbourLists, solver.Simulation.lists_due). The test ages them through a
plate impact, at 7 m/s so the plate's own motion counts, then compares the rates computed
from the aged lists with those from lists built afresh for the same state: a pair missing
from the aged lists (a ghost not yet chosen, a trigger that fires too late) changes a
particle's acceleration by a whole pair's share, far above the rounding of a reordered sum.
"""

import numpy as np
import pytest
from conftest import SCENES

from taichi_sph.config import scene as scene_mod
from taichi_sph.sph.particles import FLUID, RETIRED
from taichi_sph.sph.solver import LIST_OVERFLOW, BlowUp, Simulation

COARSE = ["resolution.dx=0.04", "plate.velocity=7", "time.end=0.01"]


def advance(sim, steps):
    for _ in range(steps):
        sim.step()
        if sim.probe_rows == sim.probes.chunk:
            sim.take_probe_rows()


def rates(sim):
    """(acceleration, density rate, mean neighbours) for the current state and lists."""
    sim.prepare_sorted()
    sim.run_pass("rates")
    return (sim.particles.acceleration.to_numpy(), sim.particles.density_rate.to_numpy(), sim.mean_neighbours())


def test_aged_lists_give_the_rates_of_fresh_ones(arch):
    s = scene_mod.load(SCENES / "plate2d.toml", COARSE)
    sim = Simulation(s)
    aged_steps = []
    for _ in range(6):
        builds = sim.list_builds
        advance(sim, 30 if arch == "cpu" else 12)
        aged_steps.append(sim.list_builds - builds)
        acc, drho, neighbours = rates(sim)
        sim.lists_valid = False  # the same state with lists built now
        acc_fresh, drho_fresh, neighbours_fresh = rates(sim)
        assert neighbours == neighbours_fresh
        # f32 sums in another order: a few 1e-7 of the largest value
        assert np.abs(acc - acc_fresh).max() <= 1e-5 * np.abs(acc_fresh).max()
        assert np.abs(drho - drho_fresh).max() <= 1e-5 * np.abs(drho_fresh).max()
    # the lists did age: most intervals ran on lists built several steps before
    assert sum(n <= 3 for n in aged_steps) >= 4, aged_steps


def test_skin_sets_how_long_lists_last(cpu):
    lasting = {}
    for skin in (0.0, 0.3):
        s = scene_mod.load(SCENES / "plate2d.toml", COARSE + [f"resolution.skin_over_dx={skin}"])
        sim = Simulation(s)
        advance(sim, 60)
        lasting[skin] = sim.list_builds
    assert lasting[0.0] == 60  # no skin: a build every step, as a plain cell search
    assert lasting[0.3] <= 12  # at 7 m/s, C = 0.1: the lists last 5 steps or more


@pytest.mark.quick
def test_a_full_list_stops_the_run_with_the_reason(cpu):
    s = scene_mod.load(SCENES / "plate2d.toml", COARSE)
    sim = Simulation(s)
    sim.lists.width = 8  # before the kernels compile: rows of 8 where ~20 neighbours are wanted
    with pytest.raises(BlowUp) as failure:
        sim.step()
    assert failure.value.code == LIST_OVERFLOW
    assert "neighbour list" in str(failure.value) and "held" in str(failure.value)


def listed_rows(lists):
    """Each listed slot's entries, read from the pool by the row map (row_of, slice_start)."""
    n = int(lists.built_n[None])
    row_of = lists.row_of.to_numpy()[: n + 1]
    starts, table = lists.slice_start.to_numpy(), lists.table.to_numpy()
    count = lists.row_count.to_numpy()
    rows = {}
    for k in np.flatnonzero(np.diff(row_of) == 1):
        r = row_of[k]
        place = starts[r // lists.slice] + r % lists.slice + lists.slice * np.arange(count[r])
        rows[k] = table[place]
    return rows


@pytest.mark.parametrize("slice_rows", [1, 32])  # 32: the GPU's layout (column_major), here on a CPU
def test_rows_of_the_fluid_slots_only_hold_a_brute_force_search(cpu, slice_rows):
    """Rows exist for the fluid slots only (none for ghosts), and the row each fluid slot is
    mapped to holds exactly its neighbours within 2h + skin, as a search over every slot finds."""
    s = scene_mod.load(SCENES / "plate2d.toml", COARSE)
    sim = Simulation(s)
    sim.lists.slice = slice_rows  # before the kernels compile (the slice fields are sized for 1)
    advance(sim, 40)  # the plate in the water: tank and plate ghosts among the neighbours
    sim.lists_valid = False
    sim.prepare_sorted()
    lists, p = sim.lists, sim.particles
    assert lists.rows == p.n_fluid < p.capacity
    assert lists.table.shape[0] == lists.rows * lists.width  # no row for a ghost slot
    n = p.n_fluid + int(p.ghost_count[None])
    tag = p.tag_s.to_numpy()[:n]
    x = p.position_s.to_numpy()[:n].astype(np.float64)
    fluid = np.flatnonzero(tag == FLUID)
    assert (tag != FLUID).sum() > 100  # ghosts are there, and get no row
    rows = listed_rows(lists)
    assert sorted(rows) == list(fluid)
    searched = tag != RETIRED
    r2 = lists.radius2
    for k in fluid:
        d2 = ((x - x[k]) ** 2).sum(axis=1)
        inside = searched & (d2 < r2)
        inside[k] = False
        listed = np.zeros(n, dtype=bool)
        listed[rows[k]] = True
        assert len(rows[k]) == listed.sum(), k  # no slot twice
        differ = np.flatnonzero(listed != inside)
        # f32 against f64 distances: only pairs on the radius itself may differ
        assert np.all(np.abs(d2[differ] - r2) <= 1e-5 * r2), (k, differ)
    assert int(lists.entries_built[None]) >= sum(len(v) for v in rows.values())
