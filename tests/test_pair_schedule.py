"""The two schedules of the pair sweeps (fluid.FluidModel) give the same rates and the same
Shepard filter.

`striped` (the CPU default) computes each pair once, by the slot that owns it, and hands the
mirror term to the neighbour; `full` (the GPU default) computes it from both sides. A pair
owned twice would be counted twice, a pair owned by neither not at all, a mirror term with
the wrong sign would push instead of pull: each changes a rate by a whole pair's share, far
above the 1e-5 that f32 sums in another order differ by. The mirror terms of the optional
models (delta-SPH diffusion, Monaghan viscosity) are checked with those models on.
"""

import numpy as np
import pytest
from conftest import SCENES

from taichi_sph.config import scene as scene_mod
from taichi_sph.sph.particles import FLUID
from taichi_sph.sph.solver import Simulation

IMPACT = ["resolution.dx=0.04", "plate.velocity=7", "time.end=0.01"]


def advance(sim, steps):
    for _ in range(steps):
        sim.step()
        if sim.probe_rows == sim.probes.chunk:
            sim.take_probe_rows()


def rates(sim):
    sim.prepare_sorted()
    sim.run_pass("rates")
    return sim.particles.acceleration.to_numpy(), sim.particles.density_rate.to_numpy()


@pytest.mark.parametrize("models", [[], ["fluid.delta_sph=0.1", "fluid.artificial_viscosity=0.1"]],
                         ids=["seed scheme", "delta-SPH and Monaghan"])
def test_striped_sweeps_equal_full_sweeps(cpu, models):
    s = scene_mod.load(SCENES / "plate2d.toml", IMPACT + models)
    full = Simulation(s, schedule="full")
    striped = Simulation(s, schedule="striped")
    advance(full, 40)  # into the impact: plate ghosts, a moving plate, unequal densities
    state = full.state()
    striped.set_state(**state, time=full.time, step=full.step_count)
    acc_full, drho_full = rates(full)
    acc_striped, drho_striped = rates(striped)
    assert np.abs(drho_full).max() > 0 and np.abs(acc_full).max() > 0
    assert np.abs(acc_striped - acc_full).max() <= 1e-5 * np.abs(acc_full).max()
    assert np.abs(drho_striped - drho_full).max() <= 1e-5 * np.abs(drho_full).max()

    # the Shepard filter, striped too, from the same state
    before = full.particles.density.to_numpy()
    filtered = []
    for sim in (full, striped):
        sim.run_pass("shepard")
        filtered.append(sim.particles.density.to_numpy())
    change = np.abs(filtered[0] - before).max()
    assert change > 1e-3 * s.fluid.rho0  # the filter does change densities here
    # a wrong mirror term (a missed pair, the volume of the wrong side) moves the filtered
    # density by a good part of the change; f32 rounding by a few 1e-5 of it
    assert np.abs(filtered[1] - filtered[0]).max() <= 1e-3 * change


@pytest.mark.quick
def test_every_listed_pair_has_one_owner_first_in_its_row(cpu):
    s = scene_mod.load(SCENES / "plate2d.toml", IMPACT)
    sim = Simulation(s)
    advance(sim, 40)
    sim.lists_valid = False
    sim.prepare_sorted()
    lists = sim.lists
    tag = sim.particles.tag_s.to_numpy()
    count, owned = lists.count.to_numpy(), lists.owned_count.to_numpy()
    rows = lists.index.to_numpy().reshape(-1, lists.width)  # row-major on cpu
    listed = tag == FLUID
    owners = {}
    reach = 0
    for k in np.flatnonzero(listed):
        row = rows[k, :count[k]]
        mine = ~listed[row] | (row > k)
        assert mine[:owned[k]].all() and not mine[owned[k]:].any(), k  # owned pairs first
        for j in row[mine & listed[row]]:
            owners[(k, j)] = owners.get((k, j), 0) + 1
            reach = max(reach, j - k)
        for j in row[~mine]:  # the pair is listed from j's side and owned there
            assert k in rows[j, :owned[j]], (k, j)
    assert owners and max(owners.values()) == 1
    assert int(lists.reach[None]) == reach



@pytest.mark.parametrize("preset", ["seed", "accurate"])
def test_packed_sorted_records_step_to_the_same_bits(cpu, preset):
    """The CPU's sorted attributes as one record per slot (particles.Particles, `packed`) and
    the GPU's one array per attribute hold the same numbers: a field placed at the wrong
    offset or left out of the record changes the state after the first step."""
    s = scene_mod.load(SCENES / "plate2d.toml", IMPACT + [f"numerics.preset={preset}"])
    packed, separate = Simulation(s, packed=True), Simulation(s, packed=False)
    advance(packed, 60)
    advance(separate, 60)
    a, b = packed.state(), separate.state()
    assert packed.time == separate.time > 0
    for key in ("position", "velocity", "density", "tag"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert np.abs(a["velocity"]).max() > 0.1  # the plate is in the water: the pairs did work
