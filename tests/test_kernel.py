"""The Wendland C2 kernel: normalisation in 2D and 3D, odd gradient, Taichi = numpy."""

import math

import numpy as np
import pytest
import taichi as ti
from conftest import QUICK_ON_CPU

from taichi_sph.sph import kernel


@pytest.mark.quick
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("h", [0.013, 1.0])
def test_kernel_integrates_to_one(dim, h):
    # radial quadrature: int W dV = int_0^2h W(r/h) S_d r^(d-1) dr, S_2 = 2 pi, S_3 = 4 pi
    r = np.linspace(0.0, 2.0 * h, 200001)
    w = kernel.w_numpy(r / h, dim, h)
    shell = 2 * math.pi * r if dim == 2 else 4 * math.pi * r ** 2
    integral = np.trapezoid(w * shell, r)
    assert integral == pytest.approx(1.0, abs=1e-6)


def test_seed_3d_constant_does_not_normalise():
    # the seed paper prints a_3 = 7/(8 pi h^3); docs/physics.md §2 corrects it to 21/(16 pi h^3)
    assert kernel.normalisation(3, 1.0) / (7 / (8 * math.pi)) == pytest.approx(1.5)


@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_vanishes_outside_support_and_is_continuous(dim):
    q = np.array([1.999999, 2.0, 2.5])
    w = kernel.w_numpy(q, dim, 1.0)
    assert w[0] == pytest.approx(0.0, abs=1e-20)
    assert w[1] == 0.0 and w[2] == 0.0


@pytest.mark.quick
@pytest.mark.parametrize("dim", [2, 3])
def test_gradient_is_odd_and_matches_finite_differences(dim):
    rng = np.random.default_rng(1)
    h = 0.5
    x = rng.uniform(-0.9, 0.9, size=(50, dim))
    g = kernel.grad_w_numpy(x, h)
    np.testing.assert_allclose(kernel.grad_w_numpy(-x, h), -g, rtol=0, atol=1e-14)
    eps = 1e-6
    for a in range(dim):
        step = np.zeros(dim)
        step[a] = eps
        w_plus = kernel.w_numpy(np.linalg.norm(x + step, axis=1) / h, dim, h)
        w_minus = kernel.w_numpy(np.linalg.norm(x - step, axis=1) / h, dim, h)
        np.testing.assert_allclose(g[:, a], (w_plus - w_minus) / (2 * eps), rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("arch", QUICK_ON_CPU, indirect=True)
def test_taichi_functions_match_numpy(arch):
    n = 64
    q = np.linspace(0.0, 2.2, n)
    h = 0.02
    a_d = kernel.normalisation(2, h)
    qf = ti.field(ti.f32, n)
    out = ti.field(ti.f32, (n, 2))
    qf.from_numpy(q.astype(np.float32))

    @ti.kernel
    def evaluate():
        for i in range(n):
            out[i, 0] = kernel.wendland_w(qf[i], a_d)
            out[i, 1] = kernel.wendland_f(qf[i], a_d, h)

    evaluate()
    res = out.to_numpy()
    np.testing.assert_allclose(res[:, 0], kernel.w_numpy(q, 2, h), rtol=1e-5, atol=1e-3)
    # F(q) * x_ij = grad W: compare along x for r = q h
    x = np.stack([q * h, np.zeros(n)], axis=1)
    np.testing.assert_allclose(res[1:, 1] * q[1:] * h, kernel.grad_w_numpy(x, h)[1:, 0], rtol=1e-4, atol=1e-2)
