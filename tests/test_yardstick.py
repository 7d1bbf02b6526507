"""The yardstick's plain loop computes the WCSPH rates it claims: against a direct sum over all pairs."""

import math

import numpy as np
import pytest


@pytest.mark.quick
def test_yardstick_rates_match_a_direct_sum_over_all_pairs(cpu):
    from taichi_sph.studies.yardstick import Yardstick

    rng = np.random.default_rng(7)
    dx, h, rho0, c0, gamma, g = 0.01, 0.013, 1000.0, 50.0, 7, 9.81
    grid = np.stack(np.meshgrid(np.arange(12), np.arange(8), indexing="ij"), -1).reshape(-1, 2)
    x = (grid + 0.5) * dx + rng.uniform(-0.2, 0.2, grid.shape) * dx
    rho = rho0 * (1 + rng.uniform(-0.01, 0.01, len(x)))
    v = rng.uniform(-1, 1, x.shape)
    mass = rho0 * dx * dx
    stick = Yardstick(x, rho, h=h, mass=mass, rho0=rho0, c0=c0, gamma=gamma, gravity=g, upper=(0.2, 0.2), dt=1e-6)
    stick.v.from_numpy(v.astype(np.float32))
    stick.step()

    a_d = 7 / (4 * math.pi * h * h)
    p = c0 * c0 * rho0 / gamma * ((rho / rho0) ** gamma - 1)
    x_ij = x[:, None, :] - x[None, :, :]
    q = np.linalg.norm(x_ij, axis=-1) / h
    f = np.where((q < 2) & (q > 0), -5 * a_d * np.clip(1 - q / 2, 0, None) ** 3 / h ** 2, 0.0)
    grad = f[..., None] * x_ij
    drho = mass * np.einsum("ijk,ijk->i", v[:, None, :] - v[None, :, :], grad)
    acc = -mass * np.einsum("ij,ijk->ik", (p / rho ** 2)[:, None] + (p / rho ** 2)[None, :], grad)
    acc[:, 1] -= g
    assert stick.drho.to_numpy() == pytest.approx(drho, rel=1e-4, abs=1e-3 * np.abs(drho).max())
    assert stick.a.to_numpy() == pytest.approx(acc, rel=1e-4, abs=1e-3 * np.abs(acc).max())
