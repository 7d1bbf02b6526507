"""`taichi-sph cushion`: the lumped air cushion (analysis/cushion.py, docs/physics.md §17) for a
2D plate scene's constants, one case or the seed's matrix, beside the FROTH experiment.

    taichi-sph cushion plate2d_air --set plate.velocity=7 --set fluid.aeration=0.016
    taichi-sph cushion plate2d_air --matrix [--json]

The scene gives the plate (width, gap, speed), the water (plate2d_air: pure water at 1480 m/s or
the bubbly mixture) and the air; nothing is run, and nothing is fitted to the experiment.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from taichi_sph.analysis import series
from taichi_sph.analysis.reference_tables import ReferenceTables, load_reference, same_aeration
from taichi_sph.config import scene as scene_mod
from taichi_sph.studies import sweep
from taichi_sph.units import MS_PER_S, PA_PER_BAR, PERCENT

if TYPE_CHECKING:  # analysis.cushion reads sph.mixture, which imports taichi: loaded when a case is solved,
    from taichi_sph.analysis import cushion  # so that the command line's parser stays free of it

DEFAULT_SCENE = "plate2d_air"
SHAPES = ("strip", "square")  # analysis.cushion.SHAPES
PROBE = "P2"  # the experiment's centre probe, which the uniform pocket's pressure stands for


@dataclass(frozen=True)
class CushionCase:
    """One case's answer beside the experiment's P2 (peak, and impulse in pure water)."""

    velocity: float
    aeration: float
    shape: str
    peak: cushion.CushionPeak
    experiment_bar: float | None
    experiment_impulse_pa_s: float | None

    @property
    def peak_bar(self) -> float:
        return self.peak.peak_pa / PA_PER_BAR

    @property
    def ratio(self) -> float | None:
        return None if self.experiment_bar is None else self.peak_bar / self.experiment_bar

    @property
    def impulse_ratio(self) -> float | None:
        e = self.experiment_impulse_pa_s
        return None if e is None else self.peak.impulse_pa_s / e

    def as_dict(self) -> dict:
        p = self.peak
        return {"velocity": self.velocity, "aeration": self.aeration, "shape": self.shape, "peak_pa": p.peak_pa,
                "peak_time_s": p.peak_time_s, "contact_time_s": p.contact_time_s, "gap_m": p.gap_m,
                "surface_speed": p.surface_speed, "air_left": p.air_left, "impulse_pa_s": p.impulse_pa_s,
                "experiment_pa": None if self.experiment_bar is None else self.experiment_bar * PA_PER_BAR,
                "ratio_experiment": self.ratio, "experiment_impulse_pa_s": self.experiment_impulse_pa_s,
                "impulse_ratio_experiment": self.impulse_ratio}

    def line(self) -> str:
        p = self.peak
        text = (f"{self.shape}, V = {self.velocity:g} m/s, aeration {self.aeration * PERCENT:g} %: "
                f"P2 {self.peak_bar:.2f} bar at {p.peak_time_s * MS_PER_S:.3f} ms (the plate would touch the "
                f"still surface at {p.contact_time_s * MS_PER_S:.3f} ms), gap {p.gap_m * 1e6:.1f} um, the surface at "
                f"{p.surface_speed:.2f} m/s, {p.air_left * PERCENT:.1f} % of the air left; impulse "
                f"{p.impulse_pa_s:.0f} Pa s")
        if self.ratio is not None:
            text += f"; experiment {self.experiment_bar:g} bar ({self.ratio:.2f}x)"
        if self.impulse_ratio is not None:
            text += f", impulse {self.experiment_impulse_pa_s:g} Pa s ({self.impulse_ratio:.2f}x)"
        return text


def case(scene: scene_mod.Scene, reference: ReferenceTables | None = None, shape: str | None = None) -> CushionCase:
    """The cushion of `scene` (its plate's speed and its water's aeration) beside the experiment."""
    from taichi_sph.analysis import cushion

    reference = reference or load_reference()
    model = cushion.from_scene(scene, shape)
    velocity = model.velocity
    aeration = scene.fluid.aeration
    ref = reference.peak(aeration, velocity, PROBE)
    impulse = reference.impulse(velocity, PROBE) if same_aeration(aeration, 0.0) else None
    return CushionCase(velocity=velocity, aeration=aeration, shape=model.shape, peak=cushion.solve(model),
                       experiment_bar=None if ref is None else ref.experiment_bar,
                       experiment_impulse_pa_s=None if impulse is None else impulse.experiment_pa_s)


def matrix(scene: str = DEFAULT_SCENE, overrides: list[str] = (), shape: str | None = None) -> list[CushionCase]:
    """Every case of the seed's matrix (plate.velocity x fluid.aeration) on `scene`."""
    reference = load_reference()
    return [case(scene_mod.load(scene, [*overrides, f"plate.velocity={c.velocity:g}",
                                        f"fluid.aeration={c.aeration:g}"]), reference, shape)
            for c in sweep.matrix_cases()]


def mean_log_ratio(cases: list[CushionCase]) -> float:
    """Mean |ln(P2 / experiment)| over the cases with an experiment."""
    return series.mean_abs_log(c.ratio for c in cases)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("cushion", help="the lumped air cushion under a 2D plate (physics.md §17), "
                                              "against the experiment; numpy, no run")
    p.add_argument("scene", nargs="?", default=DEFAULT_SCENE,
                   help=f"a 2D plate scene whose plate starts above the water (default {DEFAULT_SCENE})")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set plate.velocity=7 --set fluid.aeration=0.016")
    p.add_argument("--matrix", action="store_true",
                   help="every case of the seed's matrix (4, 5, 7 m/s x 0, 0.78, 1.02, 1.6 %% air)")
    p.add_argument("--shape", choices=SHAPES,
                   help="strip: the 2D plate per unit span; square: a square plate of side plate.width, as the "
                        "experiment's (default: a 2D scene's strip, a 3D scene's square)")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def cmd_cushion(args) -> int:
    import json
    import os

    if args.json:  # sph.mixture's numpy twins come with taichi, whose banner would precede the JSON
        os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "false")

    if args.matrix:
        cases = matrix(args.scene, args.set, args.shape)
    else:
        cases = [case(scene_mod.load(args.scene, args.set), shape=args.shape)]
    if args.json:
        document = {"cases": [c.as_dict() for c in cases]}
        if args.matrix:
            document["mean_abs_log_ratio"] = mean_log_ratio(cases)
        print(json.dumps(document, indent=2))
        return 0
    print("lumped air cushion (docs/physics.md §17):")
    for c in cases:
        print(f"  {c.line()}")
    if args.matrix:
        n = sum(c.ratio is not None for c in cases)
        print(f"  mean |ln(P2 / experiment)| over the {n} cases with an experiment: {mean_log_ratio(cases):.3f}")
    return 0
