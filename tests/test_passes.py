"""The step as a sequence of passes (sph/passes.py): each scheme's passes in its order, and a
body the scene does not have adds none, so a single-phase scene's step runs none of the air's
code (sph/air.py); with [air] the air joins the water's gather and takes over its filter and
rates."""

import pytest
from conftest import SCENES

from taichi_sph.config import scene
from taichi_sph.sph import air, passes
from taichi_sph.sph.fluid import FluidModel
from taichi_sph.sph.solver import Simulation, body_types

COARSE = ["resolution.dx=0.04", "tank.length=1.0", "tank.water_depth=0.3"]


def owners(sim) -> set[type]:
    """The classes whose ti.funcs the step's kernels call as passes."""
    return {type(p.run.__self__) for p in sim.passes + sim.prime_passes + sim.gather_passes}


@pytest.mark.quick
@pytest.mark.parametrize("scheme", ["euler", "verlet", "symplectic", "symplectic1"])
def test_a_single_phase_step_has_no_air_pass(cpu, scheme):
    s = scene.load(SCENES / "plate2d.toml", COARSE + [f"time.scheme={scheme}", "time.shepard_every=0"])
    assert body_types(s) == (FluidModel,)
    sim = Simulation(s)
    assert sim.bodies == (sim.fluid,) and sim.phases is sim.fluid
    roles = {"symplectic": passes.SYMPLECTIC_PASSES, "symplectic1": passes.LAGGED_PASSES}.get(
        scheme, passes.STEP_PASSES)
    assert sim.pass_names == roles  # one pass a role, named by it
    assert not any(name.startswith("air.") for name in sim.pass_names)
    assert air.AirPhase not in owners(sim)


@pytest.mark.quick
def test_the_air_joins_the_gather_and_takes_over_the_filter_and_the_rates(cpu):
    s = scene.load(SCENES / "plate2d_air.toml", ["resolution.dx=0.02", "time.scheme=euler"])
    assert body_types(s) == (FluidModel, air.AirPhase)
    sim = Simulation(s)
    assert isinstance(sim.phases, air.AirPhase) and sim.bodies[0] is sim.fluid
    assert sim.pass_names == ("ghosts", "gather", "air.gather", "air.shepard", "air.rates", "probes", "integrate")
    assert [p.phase for p in sim.passes] == ["ghosts", "gather", "gather", "shepard", "rates", "probes", "integrate"]
    assert sim.fluid.striped is False  # the air's sweeps are from both sides of each pair
    with pytest.raises(ValueError, match="schedule"):
        Simulation(s, schedule="striped")


@pytest.mark.quick
def test_second_stage_passes_take_the_half_step():
    class Body:
        def passes(self, role, before):
            return before + ((role, f"run {role}"),)

    core = {role: role for role in passes.CORE_ROLES}
    built = passes.build(passes.SYMPLECTIC_PASSES, core, [Body()])
    assert tuple(p.name for p in built) == passes.SYMPLECTIC_PASSES
    assert [p.name for p in built if p.half_step] == ["gather2", "rates2"]  # the core's own compute theirs
    assert {p.name: p.phase for p in built}["ghosts2"] == "ghosts"
    assert {p.name: p.phase for p in built}["correct"] == "integrate"
