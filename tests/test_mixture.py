"""The bubbly mixture (sph/mixture.py): Eq. 16.1 against Wood's and Brennen's sound speeds,
its inverse table against the closed form, and the kernels' inverse against the numpy twin."""

import numpy as np
import pytest
import taichi as ti
from conftest import SCENES

from taichi_sph.config import scene
from taichi_sph.config.scene import brennen_sound_speed
from taichi_sph.errors import SceneError
from taichi_sph.sph import eos, mixture

P0 = 101325.0


def args(alpha, k=1.0):
    return alpha, 1000.0, 1480.0, 1.2, P0, k


@pytest.mark.quick
@pytest.mark.parametrize("alpha", [0.0078, 0.0102, 0.016])
def test_sound_speed_at_the_atmosphere_is_woods_and_brennens(alpha):
    """The slope of Eq. 16.1 at p0 is Wood's sound speed; with an incompressible liquid it is
    Brennen's 114, 100, 80 m/s at 1 atm (k = 1)."""
    rho = lambda p: mixture.density_np(p, *args(alpha))  # noqa: E731
    dp = 1.0
    slope = 2 * dp / (rho(dp) - rho(-dp))
    assert np.sqrt(slope) == pytest.approx(mixture.wood_sound_speed(*args(alpha)), rel=1e-4)
    brennen = brennen_sound_speed(alpha, P0, 1.0, 1000.0, 1.2)
    assert mixture.wood_sound_speed(*args(alpha)) == pytest.approx(brennen, rel=0.01)


def test_bubbles_close_with_the_pressure():
    """At twice the atmosphere an isothermal bubble has half its volume: the void fraction
    alpha = x rho / rho_g is (alpha0 / 2) / (1 - alpha0 / 2) (to the liquid's compression, 5e-5)."""
    alpha0 = 0.016
    x = mixture.gas_mass_fraction(alpha0, 1000.0, 1.2)
    rho = mixture.density_np(P0, *args(alpha0))
    alpha = x * rho / (1.2 * 2.0)
    assert alpha == pytest.approx(0.5 * alpha0 / (1 - 0.5 * alpha0), rel=1e-4)
    assert mixture.density_np(0.0, *args(alpha0)) == pytest.approx(mixture.reference_density(alpha0, 1000.0, 1.2))


@pytest.mark.quick
def test_without_bubbles_the_mixture_is_taits_water():
    p = np.array([-5e4, 0.0, 1e6])
    assert mixture.density_np(p, *args(0.0)) == pytest.approx(eos.density_np(p, 1000.0, 1480.0, 7.0), rel=1e-12)


def test_the_table_inverts_the_closed_form():
    p = np.array([-9e4, -1e4, 0.0, 3e4, 1e6, 2e7])
    rho = mixture.density_np(p, *args(0.0102))
    assert mixture.pressure_np(rho, *args(0.0102)) == pytest.approx(p, rel=1e-5, abs=0.1)


@pytest.mark.quick
@pytest.mark.parametrize("fp", [32, 64])
def test_kernel_inverse_matches_the_numpy_twin(fp):
    from taichi_sph.platform import backend
    backend.init("cpu", fp)
    real = ti.f32 if fp == 32 else ti.f64
    water = mixture.BubblyWater(*args(0.0078), real)
    rho = mixture.density_np(np.array([-9e4, -2e4, 0.0, 1e4, 3e5, 4e6, 5e7]), *args(0.0078))
    out = ti.field(real, len(rho))
    rho_field = ti.field(real, len(rho))
    rho_field.from_numpy(rho.astype(np.float32 if fp == 32 else np.float64))

    n = len(rho)

    @ti.kernel
    def invert():
        for i in range(n):
            out[i] = water.pressure(rho_field[i])

    invert()
    expected = mixture.pressure_np(rho_field.to_numpy().astype(float), *args(0.0078))
    # float32 densities carry 6e-8 of 1000 kg/m^3: about 1e-4 of them in the mixture's compliance
    assert out.to_numpy() == pytest.approx(expected, rel=1e-6 if fp == 64 else 2e-3, abs=1e-3 if fp == 64 else 50.0)


def closed_form_sound_speed(gauge, alpha):
    """sqrt(dP/drho) of Eq. 16.1 by a central difference of its closed form, 0.1 % of P wide."""
    dp = 1e-3 * (P0 + gauge)
    rho = lambda p: mixture.density_np(p, *args(alpha))  # noqa: E731
    return np.sqrt(2 * dp / (rho(gauge + dp) - rho(gauge - dp)))


def test_the_local_sound_speed_rises_from_woods_towards_the_liquids():
    """Eq. 16.3: the table's slope is the closed form's sqrt(dP/drho) (to the table's spacing,
    0.25 % in P per interval), Wood's at p0, and it rises with the pressure towards 1480 m/s."""
    alpha = 0.0078
    gauge = np.array([-5e4, 0.0, 1e5, 1e6, 1e7, 1e8])
    rho = mixture.density_np(gauge, *args(alpha))
    c = mixture.sound_speed_np(rho, *args(alpha))
    assert c == pytest.approx(closed_form_sound_speed(gauge, alpha), rel=3e-3)
    assert c[1] == pytest.approx(mixture.wood_sound_speed(*args(alpha)), rel=3e-3)
    assert np.all(np.diff(c) > 0) and 1000.0 < c[-1] < 1480.0 * 1.5
    # without bubbles it is the liquid's Tait c0 (rho / rho0)^3
    water = mixture.sound_speed_np(np.array([1000.0, 1010.0]), *args(0.0))
    assert water == pytest.approx(1480.0 * (np.array([1000.0, 1010.0]) / 1000.0) ** 3, rel=1e-3)


@pytest.mark.parametrize("fp", [32, 64])
def test_kernel_sound_speed_matches_the_numpy_twin(fp):
    from taichi_sph.platform import backend
    backend.init("cpu", fp)
    real = ti.f32 if fp == 32 else ti.f64
    water = mixture.BubblyWater(*args(0.016), real)
    rho = mixture.density_np(np.array([-9e4, 0.0, 2e5, 3e6, 5e7]), *args(0.016))
    rho_field = ti.field(real, len(rho))
    rho_field.from_numpy(rho.astype(np.float32 if fp == 32 else np.float64))
    out = ti.field(real, len(rho))
    n = len(rho)

    @ti.kernel
    def speeds():
        for i in range(n):
            out[i] = water.sound_speed(rho_field[i])

    speeds()
    expected = mixture.sound_speed_np(rho_field.to_numpy().astype(float), *args(0.016))
    assert out.to_numpy() == pytest.approx(expected, rel=1e-6 if fp == 64 else 2e-2)


@pytest.mark.quick
def test_bubbly_scene_keys_are_checked():
    s = scene.load(SCENES / "plate2d_air.toml", ["fluid.aeration=0.0078"])
    assert eos.is_bubbly(s)
    assert s.particle_mass == pytest.approx(mixture.reference_density(0.0078, 1000.0, 1.2) * s.resolution.dx ** 2)
    with pytest.raises(SceneError, match="fluid.aeration"):
        scene.load(SCENES / "plate2d_air.toml", ["fluid.aeration=0.25"])
    with pytest.raises(SceneError, match="fluid.c0"):
        scene.load(SCENES / "plate2d_air.toml", ["fluid.aeration=0.01", "fluid.c0=brennen"])
    assert not eos.is_bubbly(scene.load(SCENES / "plate2d.toml", ["fluid.aeration=0.0078", "fluid.c0=122"]))


def test_the_piston_shock_into_bubbly_water():
    """Eq. 16.4 (analysis.bubbly_shock): with a stiff liquid and isothermal bubbles it is the
    closed form q^2 = K (q + p0), K = rho_m0 V^2 / alpha0; without bubbles it is Tait water's
    piston, rho0 c0 V (1 + 2V/c0) (Eq. 12.3) to its second-order remainder."""
    from taichi_sph.analysis.bubbly_shock import shock_pressure
    for alpha, v in ((0.0078, 4.0), (0.016, 7.0)):
        stiff = (alpha, 1000.0, 1e7, 1.2, P0, 1.0)
        k = mixture.reference_density(alpha, 1000.0, 1.2) * v ** 2 / alpha
        assert shock_pressure(v, *stiff) == pytest.approx((k + np.sqrt(k * k + 4 * k * P0)) / 2, rel=1e-3)
    assert shock_pressure(4.0, *args(0.0)) == pytest.approx(1000 * 1480 * 4 * (1 + 8 / 1480), rel=1e-4)
    assert shock_pressure(4.0, *args(0.0078)) < shock_pressure(4.0, *args(0.0)) / 2  # the bubbles' compliance
    with pytest.raises(ValueError, match="velocity = 0"):
        shock_pressure(0.0, *args(0.0078))
