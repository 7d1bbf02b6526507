"""The 3D path: the seed's plate at coarse resolution (the same dimension-generic code as 2D)."""

import numpy as np

from taichi_sph import analysis, scene
from taichi_sph.solver import Simulation

from conftest import SCENES
from test_physics import run_probes


def test_coarse_3d_impact_is_symmetric_and_acoustic(cpu):
    s = scene.load(SCENES / "plate3d.toml", ["resolution.dx=0.04", "time.end=0.0012"])
    assert s.n_fluid == 40 * 40 * 8
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    names = [pr.name for pr in s.probes]
    edges = np.array([p[:, names.index(n)].max() for n in ("XM", "XP", "YM", "YP")])
    # the case is symmetric in x and y: the four edge probes agree within 5 %
    assert edges.max() / edges.min() < 1.05
    centre = p[:, names.index("C")]
    theory = analysis.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    assert 0.9 * theory < centre.max() < 1.8 * theory
    assert np.all(np.isfinite(p))
