"""The integrators' ti.funcs against their numpy twins, and the twins against the schemes'
defining properties (Euler: x advanced with the mean of old and new velocity; Verlet and the
symplectic predictor-corrector: exact for constant acceleration)."""

import numpy as np
import pytest
import taichi as ti

from taichi_sph.sph import integrators


@pytest.mark.quick
def test_ti_funcs_match_their_numpy_twins(cpu):
    rng = np.random.default_rng(3)
    n = 64
    x, u, a, u_prev = (rng.normal(size=(n, 2)).astype(np.float32) for _ in range(4))
    rho, drho, rho_prev = (rng.normal(1000.0, 5.0, size=n).astype(np.float32) for _ in range(3))
    dt = np.float32(1e-3)
    out = {k: np.zeros((n, 2), np.float32) for k in ("x", "u", "uv")}
    out.update({k: np.zeros(n, np.float32) for k in ("rho", "rhov")})

    @ti.kernel
    def step(x: ti.types.ndarray(), u: ti.types.ndarray(), rho: ti.types.ndarray(), a: ti.types.ndarray(),
             drho: ti.types.ndarray(), u_prev: ti.types.ndarray(), rho_prev: ti.types.ndarray(),
             xo: ti.types.ndarray(), uo: ti.types.ndarray(), rhoo: ti.types.ndarray(),
             uvo: ti.types.ndarray(), rhovo: ti.types.ndarray(), dt: ti.f32):
        for i in range(n):
            xi = ti.Vector([x[i, 0], x[i, 1]])
            ui = ti.Vector([u[i, 0], u[i, 1]])
            ai = ti.Vector([a[i, 0], a[i, 1]])
            x1, u1, rho1 = integrators.euler(xi, ui, rho[i], ai, drho[i], dt)
            uv, rhov = integrators.verlet_leap(ti.Vector([u_prev[i, 0], u_prev[i, 1]]), rho_prev[i], ai, drho[i], dt)
            for c in ti.static(range(2)):
                xo[i, c] = x1[c]
                uo[i, c] = u1[c]
                uvo[i, c] = uv[c]
            rhoo[i] = rho1
            rhovo[i] = rhov

    step(x, u, rho, a, drho, u_prev, rho_prev, out["x"], out["u"], out["rho"], out["uv"], out["rhov"], dt)
    x1, u1, rho1 = integrators.euler_np(x, u, rho, a, drho[:], dt)
    uv, rhov = integrators.verlet_leap_np(u_prev, rho_prev, a, drho, dt)
    np.testing.assert_allclose(out["x"], x1, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["u"], u1, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["rho"], rho1, rtol=1e-6)
    np.testing.assert_allclose(out["uv"], uv, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["rhov"], rhov, rtol=1e-6)


@pytest.mark.quick
def test_both_schemes_are_exact_for_constant_acceleration():
    # free fall from rest: x = g t^2 / 2, u = g t; Euler's position update is exact for constant
    # a, and the Verlet leap u^{n+1} = u^{n-1} + 2 a dt is exact too
    g, dt, steps = -9.81, 1e-3, 200
    x, u, u_prev = 0.0, 0.0, 0.0
    for n in range(steps):
        x_new, u_euler, _ = integrators.euler_np(x, u, 1000.0, g, 0.0, dt)
        if n > 0:
            u_leap, _ = integrators.verlet_leap_np(u_prev, 1000.0, g, 0.0, dt)
            assert abs(u_leap - u_euler) < 1e-12
        u_prev, x, u = u, x_new, u_euler
    t = steps * dt
    assert abs(x - 0.5 * g * t ** 2) < 1e-12 and abs(u - g * t) < 1e-12


@pytest.mark.quick
def test_symplectic_ti_funcs_match_their_numpy_twins(cpu):
    """The symplectic scheme's predictor and corrector (Eq. 9.4) against their numpy twins."""
    rng = np.random.default_rng(4)
    n = 64
    x, u, a, a_half = (rng.normal(size=(n, 2)).astype(np.float32) for _ in range(4))
    rho, rho_half = (rng.normal(1000.0, 5.0, size=n).astype(np.float32) for _ in range(2))
    drho, drho_half = (rng.normal(0.0, 50.0, size=n).astype(np.float32) for _ in range(2))
    dt = np.float32(1e-3)
    out = {k: np.zeros((n, 2), np.float32) for k in ("xp", "up", "xc", "uc")}
    out.update({k: np.zeros(n, np.float32) for k in ("rhop", "rhoc")})

    @ti.kernel
    def step(x: ti.types.ndarray(), u: ti.types.ndarray(), rho: ti.types.ndarray(), a: ti.types.ndarray(),
             drho: ti.types.ndarray(), rho_half: ti.types.ndarray(), a_half: ti.types.ndarray(),
             drho_half: ti.types.ndarray(), xp: ti.types.ndarray(), up: ti.types.ndarray(),
             rhop: ti.types.ndarray(), xc: ti.types.ndarray(), uc: ti.types.ndarray(), rhoc: ti.types.ndarray(),
             dt: ti.f32):
        for i in range(n):
            xi = ti.Vector([x[i, 0], x[i, 1]])
            ui = ti.Vector([u[i, 0], u[i, 1]])
            x1, u1, rho1 = integrators.symplectic_predict(xi, ui, rho[i], ti.Vector([a[i, 0], a[i, 1]]), drho[i],
                                                          0.5 * dt)
            x2, u2, rho2 = integrators.symplectic_correct(xi, ui, rho[i], rho_half[i],
                                                          ti.Vector([a_half[i, 0], a_half[i, 1]]), drho_half[i], dt)
            for c in ti.static(range(2)):
                xp[i, c] = x1[c]
                up[i, c] = u1[c]
                xc[i, c] = x2[c]
                uc[i, c] = u2[c]
            rhop[i] = rho1
            rhoc[i] = rho2

    step(x, u, rho, a, drho, rho_half, a_half, drho_half, out["xp"], out["up"], out["rhop"], out["xc"], out["uc"],
         out["rhoc"], dt)
    xp, up, rhop = integrators.symplectic_predict_np(x, u, rho, a, drho, 0.5 * dt)
    xc, uc, rhoc = integrators.symplectic_correct_np(x, u, rho, rho_half, a_half, drho_half, dt)
    for got, want in ((out["xp"], xp), (out["up"], up), (out["xc"], xc), (out["uc"], uc)):
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["rhop"], rhop, rtol=1e-6)
    np.testing.assert_allclose(out["rhoc"], rhoc, rtol=1e-6)
    # the twins' own properties: the corrector's density rate acts, in the rate's direction
    assert np.all(np.sign(rhoc - rho) == np.sign(drho_half))


@pytest.mark.quick
def test_symplectic_scheme_is_exact_for_constant_acceleration():
    """Free fall from rest through the twins: x = g t^2 / 2, u = g t to rounding; a density
    rate proportional to rho (drho/dt = k rho) grows rho as exp(k t) to second order."""
    g, k, dt, steps = -9.81, 5.0, 1e-3, 200
    x, u, rho = 0.0, 0.0, 1000.0
    for _ in range(steps):
        _, _, rho_half = integrators.symplectic_predict_np(x, u, rho, g, k * rho, 0.5 * dt)
        x, u, rho = integrators.symplectic_correct_np(x, u, rho, rho_half, g, k * rho_half, dt)
    t = steps * dt
    assert abs(x - 0.5 * g * t ** 2) < 1e-12 and abs(u - g * t) < 1e-12
    assert rho == pytest.approx(1000.0 * np.exp(k * t), rel=1e-5)  # k dt = 0.005: error ~ 200 (k dt)^3 / 12
