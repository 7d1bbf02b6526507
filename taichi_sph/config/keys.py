"""The scene's key table: every section's keys, with type, default, physical range and meaning.

Each section of a scene file is a frozen dataclass here; `key` declares one key (its default,
its range and its doc, which is also the error text). PRESETS holds the keys each numerics
preset sets, SECTIONS the sections by name. The checks that read this table (types, ranges,
geometry) and the derived quantities are in config/scene.py.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

_MISSING = dataclasses.MISSING


def key(default: Any = _MISSING, *, doc: str, gt: float | None = None, ge: float | None = None,
        lt: float | None = None, le: float | None = None, choices: tuple | None = None):
    """Declare a scene key: its default, its range and what it means (the doc is the error text)."""
    meta = dict(doc=doc, gt=gt, ge=ge, lt=lt, le=le, choices=choices)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class SceneInfo:
    name: str = key(doc="a short name for the case")
    dim: int = key(2, doc="number of dimensions", choices=(2, 3))
    description: str = key("", doc="what the scene models")


@dataclass(frozen=True)
class Tank:
    length: float = key(doc="tank length along x (m)", gt=0)
    water_depth: float = key(doc="still-water depth (m)", gt=0)
    height: float = key(doc="height of the domain above the floor (m); particles above it are retired", gt=0)
    width: float | None = key(None, doc="tank width along y (m), 3D scenes only", gt=0)
    water_length: float | None = key(None, doc="length of the still water along x (m): it fills x from the wall "
                                               "at 0 to this length, dry floor beyond (a dam break); default "
                                               "tank.length", gt=0)
    water_width: float | None = key(None, doc="width of the still water along y (m), 3D scenes only: it fills y "
                                              "from the wall at 0 to this width; default tank.width", gt=0)


@dataclass(frozen=True)
class Resolution:
    dx: float = key(doc="initial particle spacing (m)", gt=0)
    h_over_dx: float = key(1.3, doc="smoothing length over particle spacing", ge=1.0, le=2.5)
    skin_over_dx: float = key(0.3, doc="neighbour-list skin over particle spacing: lists hold the pairs within "
                                       "2h + skin and are rebuilt when particles (or the plate) have moved far "
                                       "enough to use it up (0: rebuilt every step)", ge=0.0, le=2.0)
    symmetry: tuple[str, ...] = key((), doc="mirror planes through the plate's centre, by the horizontal axis "
                                            "they cut: ['x'] (2D or 3D), ['y'] or ['x', 'y'] (3D); only the part "
                                            "of the tank on the high side of each plane is computed, its particles "
                                            "mirrored in the plane, and probes, frames and the plate map are given "
                                            "for the whole tank; needs a plate on the tank's centre along each "
                                            "axis named (empty: off, the whole tank)")
    levels: int = key(1, doc="levels of resolution: dx in the fine region, then the spacing doubled at each of "
                             "levels - 1 nested boxes outward, each level its own particles coupled to the next "
                             "through overlapping bands (docs/physics.md §8.8); 1: uniform dx", ge=1)
    fine_region: tuple[float, ...] | None = key(None, doc="the fine level's box, [x_lo, x_hi, z_lo, z_hi] in 2D, "
                                                          "[x_lo, x_hi, y_lo, y_hi, z_lo, z_hi] in 3D (m); default "
                                                          "with a plate: the plate's span and a plate width on each "
                                                          "side (or the next level's band and kernel support, if "
                                                          "wider), from its deepest travel as far down, to the top; "
                                                          "it must hold the plate's sweep; a scene without a plate "
                                                          "names it")
    level_margin: float | None = key(None, doc="how far each coarser level's box reaches past the finer one's "
                                               "on every side inside the tank (m), doubled at each level; "
                                               "default: twice what a level boundary needs, the next "
                                               "level's band and kernel support", gt=0)


@dataclass(frozen=True)
class Fluid:
    c0: float | str = key(doc='numerical sound speed (m/s), or "brennen" to derive it from aeration')
    rho0: float = key(1000.0, doc="reference density (kg/m^3)", gt=0)
    aeration: float = key(0.0, doc="air volume fraction alpha (0.0078 is 0.78 %)", ge=0, lt=0.3)
    gamma: float = key(7.0, doc="Tait exponent", gt=1)
    viscosity: float = key(1e-3, doc="dynamic viscosity mu (Pa s), Morris laminar term", ge=0)
    gravity: float = key(9.81, doc="gravitational acceleration (m/s^2), acting down the vertical axis", ge=0)
    min_pressure: float | None = key(None, doc="cavitation floor for the gauge pressure (Pa), e.g. -1.0e5; "
                                               "unset: no floor, as in the seed")
    artificial_viscosity: float = key(0.0, doc="Monaghan artificial viscosity alpha (0: off, as in the seed)",
                                      ge=0, le=1.0)
    delta_sph: float = key(0.0, doc="delta-SPH density diffusion coefficient delta of Molteni & Colagrossi "
                                    "(2009), typically 0.1 (0: off, as in the seed)", ge=0, le=1.0)
    density_diffusion: str = key("molteni", doc="form of the delta-SPH term: 'molteni' (Molteni & Colagrossi "
                                                "2009, every pair; it also diffuses the hydrostatic gradient) or "
                                                "'fourtakas' (Fourtakas et al. 2019: fluid pairs only, less the "
                                                "still tank's density gradient, so hydrostatics is kept)",
                                 choices=("molteni", "fourtakas"))
    riemann_dissipation: float = key(0.0, doc="limiter eta of the low-dissipation Riemann solver of Zhang, Hu & "
                                              "Adams (2017) in the momentum equation: in compression the pair's "
                                              "pressure gains beta rho_bar (u_L - u_R) / 2, beta = min(eta (u_L - "
                                              "u_R), c0) (0: off, as in the seed; 3 in the paper)", ge=0, le=100.0)
    mixture_pressure: float = key(1.156e5, doc="pressure p in Brennen's aerated sound speed (Pa)", gt=0)
    polytropic_k: float = key(1.0, doc="polytropic index k in Brennen's aerated sound speed", gt=0)
    gas_density: float = key(1.2, doc="air density in Brennen's aerated sound speed (kg/m^3)", gt=0)
    water_sound_speed: float = key(1480.0, doc='sound speed of pure water, used by c0 = "brennen" at aeration 0 '
                                                '(m/s)', gt=0)
    mixture: str = key("fixed_c0", doc="aerated water: 'fixed_c0', the seed's single phase at the sound speed c0 "
                                       "(a number, or Brennen's from aeration); or 'bubbly', a mixture whose bubbles "
                                       "(fluid.aeration of the volume at fluid.atmosphere) compress with the pressure "
                                       "(polytropic_k), the liquid at c0, nothing fitted",
                       choices=("fixed_c0", "bubbly"))
    atmosphere: float = key(101325.0, doc="the atmosphere's pressure (Pa), the bubbly mixture's reference", gt=0)
    initial_speed: float = key(0.0, doc="downward speed of the whole water body at t = 0 (m/s; the gas piston's "
                                        "column), the air at rest", ge=0)


@dataclass(frozen=True)
class Air:
    model: str = key("none", doc="the air phase: 'none' (single-phase water, every scene without [air]) or "
                                 "'particles' (air as SPH particles of its own, sph/air.py)",
                     choices=("none", "particles"))
    layer: float = key(0.0, doc="thickness of the air region (m): above the still surface (side = 'above') or "
                                "between the floor and the water (side = 'below', the gas piston)", ge=0)
    side: str = key("above", doc="where the air region lies: 'above' the still surface, or 'below' the water, "
                                 "whose column (tank.water_depth long) then starts on top of the layer",
                    choices=("above", "below"))
    width: float | None = key(None, doc="horizontal extent of the air region along x (and y in 3D), centred on "
                                        "the plate (or the tank); default the whole tank", gt=0)
    rho0: float = key(1.2, doc="air density at the atmosphere's pressure (kg/m^3)", gt=0)
    pressure: float = key(101325.0, doc="the atmosphere's (absolute) pressure p0 (Pa): the air's gauge 0", gt=0)
    gamma: float = key(1.4, doc="the air's adiabatic exponent: p = p0 ((rho / rho0)^gamma - 1) gauge", gt=1)
    viscosity: float = key(1.8e-5, doc="the air's dynamic viscosity (Pa s)", ge=0)
    max_compression: float = key(10.0, doc="the largest density ratio rho / rho0 the air's neighbour lists make room "
                                           "for (a particle's neighbours grow with it; a fuller list stops the run)",
                                 ge=1.0, le=100.0)


@dataclass(frozen=True)
class Plate:
    width: float = key(doc="plate width along x (m)", gt=0)
    thickness: float = key(doc="plate thickness along the vertical (m)", gt=0)
    depth: float | None = key(None, doc="plate extent along y (m), 3D scenes only", gt=0)
    centre: tuple[float, ...] | None = key(None, doc="horizontal position of the plate centre (m); "
                                                     "default: tank centre")
    gap: float = key(0.0, doc="initial clearance between the plate's bottom face and the still surface (m); "
                              "negative: the plate starts submerged, its bottom face this far below the surface")
    velocity: float = key(4.0, doc="downward impact speed (m/s), constant", ge=0)
    velocity_table: str = key("", doc="CSV of time_s,velocity_ms (downward); overrides velocity when set")


@dataclass(frozen=True)
class Time:
    end: float = key(doc="simulated end time (s)", gt=0)
    cfl: float = key(0.2, doc="Courant number C of the time-step limit", gt=0, le=1.0)
    shepard_every: int = key(10, doc="apply the Shepard density filter every N steps (0: never)", ge=0)
    scheme: str = key("euler", doc="time stepping: the seed's 'euler', 'verlet' (Monaghan 1994, neutrally "
                                   "stable; one Euler step every verlet_euler_every steps), 'symplectic' (the "
                                   "predictor-corrector of DualSPHysics, two neighbour sweeps per step) or "
                                   "'symplectic1' (the same corrector, its predictor from the previous step's "
                                   "rates: one sweep per step; needs time.shepard_every = 0)",
                      choices=("euler", "verlet", "symplectic", "symplectic1"))
    verlet_euler_every: int = key(40, doc="steps between the Verlet scheme's Euler steps, which tie its two "
                                          "interleaved sequences together", ge=1)


@dataclass(frozen=True)
class Boundary:
    ghost_pressure: str = key("copy", doc="ghost pressure: the seed's copy, or copy plus the hydrostatic difference",
                              choices=("copy", "hydrostatic"))
    plate_ghost_velocity: str = key("mirror", doc="normal velocity of the plate's ghosts: the seed's mirror "
                                                  "2 V_plate - u, or the plate's own V_plate",
                                    choices=("mirror", "plate"))
    plate_ghost_pressure: str = key("copy", doc="pressure of the plate's ghosts: their source's (copy), or from "
                                                "the wall's acoustic Riemann problem, 2 p* - p with p* = p + "
                                                "rho c0 (V_plate - u).n (riemann)",
                                    choices=("copy", "riemann"))
    tank_ghost_pressure: str = key("copy", doc="pressure of the tank's ghosts (walls and floor): their source's "
                                               "(copy, as the seed; plus the hydrostatic difference with "
                                               "ghost_pressure), or the wall's acoustic Riemann problem as for the "
                                               "plate, p* = p - rho c0 u.n (riemann)",
                                   choices=("copy", "riemann"))


@dataclass(frozen=True)
class Limits:
    max_density_deviation: float = key(0.3, doc="largest |rho/rho0 - 1| before the run is stopped as blown up", gt=0)
    min_dt: float = key(1e-10, doc="smallest time step (s) before the run is stopped as collapsed", gt=0)


@dataclass(frozen=True)
class Output:
    frame_every: float = key(0.0, doc="simulated seconds between particle frames (0: first and last only)", ge=0)
    frame_times: tuple[float, ...] = key((), doc="simulated times (s) at which a particle frame is written as "
                                                 "well, at the first step at or past each (a figure's instants)",
                                         ge=0)
    probe_chunk: int = key(256, doc="probe rows kept on the device between writes", ge=1)
    plate_map: tuple[int, ...] = key((), doc="pressure map of the plate's bottom face: probes along each "
                                             "horizontal axis, e.g. [25, 25] (empty: no map)")
    plate_map_every: int = key(10, doc="steps between stored pressure maps", ge=1)


@dataclass(frozen=True)
class Probe:
    name: str = key(doc="probe name, the HDF5 dataset /probes/<name>")
    position: tuple[float, ...] = key(doc="offset from the plate's bottom-face centre along the horizontal axes "
                                          "(on_plate), or an absolute position (m)")
    on_plate: bool = key(False, doc="ride on the plate's bottom face")


# The numerics presets (docs/accuracy.md): the keys each one sets. "seed" is the paper's
# scheme; its time step stays the scene's (plate2d needs C = 0.1 for the aerated cases).
PRESETS: dict[str, dict[tuple[str, str], Any]] = {
    "seed": {
        ("time", "scheme"): "euler", ("time", "shepard_every"): 10,
        ("fluid", "delta_sph"): 0.0, ("fluid", "density_diffusion"): "molteni",
        ("fluid", "artificial_viscosity"): 0.0, ("fluid", "riemann_dissipation"): 0.0,
        ("boundary", "plate_ghost_velocity"): "mirror", ("boundary", "plate_ghost_pressure"): "copy",
        ("boundary", "tank_ghost_pressure"): "copy",
    },
    "accurate": {
        ("time", "scheme"): "symplectic1", ("time", "cfl"): 0.4, ("time", "shepard_every"): 0,
        ("fluid", "delta_sph"): 0.1, ("fluid", "density_diffusion"): "fourtakas",
        ("fluid", "artificial_viscosity"): 0.0, ("fluid", "riemann_dissipation"): 100.0,
        ("boundary", "plate_ghost_velocity"): "mirror", ("boundary", "plate_ghost_pressure"): "riemann",
        ("boundary", "tank_ghost_pressure"): "copy",
    },
}


@dataclass(frozen=True)
class Numerics:
    preset: str = key("seed", doc="numerics preset, the keys it sets listed in docs/accuracy.md: 'seed' (the "
                                  "paper's scheme) or 'accurate' (impact pressures without ringing). Keys the "
                                  "scene file gives win over a preset the file names; a preset given with --set "
                                  "wins over the file; other --set keys win over both",
                      choices=tuple(PRESETS))


SECTIONS: dict[str, type] = {
    "scene": SceneInfo, "tank": Tank, "resolution": Resolution, "fluid": Fluid, "plate": Plate,
    "time": Time, "boundary": Boundary, "limits": Limits, "output": Output, "numerics": Numerics, "air": Air,
}
OPTIONAL_SECTIONS = {"plate", "boundary", "limits", "output", "numerics", "air"}
