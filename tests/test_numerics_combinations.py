"""Every combination of the numerics options either runs the coarse piston and plate impact
cleanly (no blow-up, no probe above 1.5x rho0 c0 V (1 + 2V/c0)) or is refused when the scene
loads, with a message naming the keys that do not combine; and a pressure far above what the
scene can make stops the run (health.PRESSURE).

The options: the integrator (3 values), density diffusion (off, Molteni's, Fourtakas'), the
Monaghan artificial viscosity (off, 0.1), the Riemann dissipation (off, eta = 100), the plate's
ghost rule (velocity mirror / plate x pressure copy / riemann) and the tank's ghost pressure
(copy, riemann): 576 combinations. Each run compiles its own kernels (the options are compiled
out with ti.static), so the test covers every PAIR of option values (a pairwise covering array,
built greedily below: 14 combinations) rather than the whole product; a fault that needs two
options together is the kind this catches.
"""

import itertools

import numpy as np
import pytest
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.sph.health import PRESSURE, BlowUp
from taichi_sph.sph.solver import Simulation

OPTIONS = {
    "time.scheme": ["euler", "verlet", "symplectic"],
    "diffusion": [(), ("fluid.delta_sph=0.1", "fluid.density_diffusion=molteni"),
                  ("fluid.delta_sph=0.1", "fluid.density_diffusion=fourtakas")],
    "fluid.artificial_viscosity": [0.0, 0.1],
    "fluid.riemann_dissipation": [0.0, 100.0],
    "plate": [("mirror", "copy"), ("plate", "copy"), ("plate", "riemann"), ("mirror", "riemann")],
    "boundary.tank_ghost_pressure": ["copy", "riemann"],
}


def pairwise(options: dict) -> list[dict]:
    """A small set of combinations in which every pair of values of two options appears
    (greedy: each new row covers the most pairs not yet covered; deterministic)."""
    names = list(options)
    uncovered = {((a, va), (b, vb)) for a, b in itertools.combinations(names, 2)
                 for va in range(len(options[a])) for vb in range(len(options[b]))}
    rows = []
    while uncovered:
        best, best_gain = None, -1
        for row in itertools.product(*(range(len(options[n])) for n in names)):
            pairs = {((a, row[i]), (b, row[j])) for (i, a), (j, b) in itertools.combinations(enumerate(names), 2)}
            gain = len(pairs & uncovered)
            if gain > best_gain:
                best, best_gain = row, gain
        uncovered -= {((a, best[i]), (b, best[j])) for (i, a), (j, b) in itertools.combinations(enumerate(names), 2)}
        rows.append({n: options[n][k] for n, k in zip(names, best)})
    return rows


def overrides(combo: dict) -> list[str]:
    velocity_rule, pressure_rule = combo["plate"]
    return [f"time.scheme={combo['time.scheme']}", f"time.cfl={CFL[combo['time.scheme']]}", *combo["diffusion"],
            f"fluid.artificial_viscosity={combo['fluid.artificial_viscosity']}",
            f"fluid.riemann_dissipation={combo['fluid.riemann_dissipation']}",
            f"boundary.plate_ghost_velocity={velocity_rule}", f"boundary.plate_ghost_pressure={pressure_rule}",
            f"boundary.tank_ghost_pressure={combo['boundary.tank_ghost_pressure']}"]


# each integrator at the time step it is meant for: the seed's Euler at plate2d's C = 0.1 (at 0.2
# it rings to 1.6x on the coarse piston), Verlet at DualSPHysics' 0.2, the symplectic scheme at the
# accurate preset's 0.3
CFL = {"euler": 0.1, "verlet": 0.2, "symplectic": 0.3}
COMBOS = pairwise(OPTIONS)
CASES = {"piston": ("piston2d", ["resolution.dx=0.04", "tank.height=1.2", "time.end=0.006"]),
         "plate": ("plate2d", ["resolution.dx=0.04", "time.end=0.002"])}


@pytest.mark.quick
def test_the_covering_array_covers_every_pair():
    names = list(OPTIONS)
    for a, b in itertools.combinations(names, 2):
        seen = {(repr(c[a]), repr(c[b])) for c in COMBOS}
        assert len(seen) == len(OPTIONS[a]) * len(OPTIONS[b]), (a, b)
    assert len(COMBOS) < 20


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("k", range(len(COMBOS)))
def test_each_combination_runs_cleanly_or_is_refused(cpu, case, k):
    name, extra = CASES[case]
    try:
        s = scene.load(name, [*extra, *overrides(COMBOS[k])])
    except SceneError as exc:  # refused at load: the message must name the keys that clash
        assert sum(key in str(exc) for key in ("time.scheme", "boundary.", "fluid.")) >= 2, str(exc)
        return
    t, p = run_probes(Simulation(s), s.time.end)  # a blow-up raises BlowUp and fails the test
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    worst = np.abs(p).max() / theory
    assert worst < 1.5, f"{COMBOS[k]}: a probe reached {worst:.2f}x theory"


def test_a_pressure_far_above_any_impact_stops_the_run(cpu):
    """A particle at 10 % over rho0 (inside the density band) in the piston at V = 2 m/s holds
    Tait's 1.4e6 Pa, above 5 rho0 c0 V = 1e6 Pa: the step after stops with the reason."""
    s = scene.load("piston2d", ["resolution.dx=0.04", "tank.height=1.2"])
    sim = Simulation(s)
    state = sim.state()
    state["density"][len(state["density"]) // 2] = 1.1 * s.fluid.rho0
    sim.set_state(**state, time=0.0, step=0)
    with pytest.raises(BlowUp, match="far above what any impact in the scene can make") as err:
        sim.step()
    assert err.value.code == PRESSURE and err.value.particle == len(state["density"]) // 2
