"""Hard cases: scene variants that push the solver where it could fail, and what each measures.

`taichi-sph hard-cases [--dx DX] [--only NAME ...] [--out DIR] [--jobs N] [--scheduler ...]`
runs each in a process of its own, on Dask or the local pool (cases.run_calls; one at a time by
default, as the table reports wall times) and writes hard_cases.md and hard_cases.json. Each case is a
shipped scene plus overrides, so any one can be rerun with `taichi-sph run SCENE --set ...`.
The tests run the same cases at dx = 0.04 (tests/test_hard_cases.py, in the test's process:
HardCase.run); the table in docs/hard-cases.md is this command at each scene's own resolution
(plate2d dx = 0.01, hydrostatic2d dx = 0.02).

A case that blows up is a result, not a crash: its row says where and when. Each case's outcome
is kept in DIR/cases/<name>.json (its log beside it), so a rerun with the same --dx and --arch
takes the outcomes already there and runs only the others (--redo runs them all).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.analysis.tables import markdown_table
from taichi_sph.errors import EXIT_INTERRUPTED, UsageError
from taichi_sph.platform import awake, backend
from taichi_sph.studies import cases


@dataclass
class Outcome:
    name: str
    overrides: list[str]
    dx: float
    status: str  # "complete" or the blow-up message
    steps: int
    wall_time: float
    metrics: dict[str, float] = field(default_factory=dict)
    summary: str = ""


def _run(s, every=0, watch=None):
    """Step scene `s` to its end on the current backend. Returns (sim, t, p, status)."""
    from taichi_sph.sph import levels
    from taichi_sph.sph.solver import BlowUp

    sim = levels.simulation(s)
    times, values = [], []
    status = "complete"
    try:
        while sim.time < s.time.end:
            sim.step()
            if sim.probe_rows == sim.probes.chunk:
                t, v = sim.take_probe_rows()
                times.append(t)
                values.append(v)
            if watch is not None and sim.step_count % every == 0:
                watch(sim)
    except BlowUp as exc:
        status = f"failed: {exc}"
    t, v = sim.take_probe_rows()
    return sim, np.concatenate(times + [t]), np.concatenate(values + [v]), status


def _impact_metrics(s, t, p) -> dict[str, float]:
    names = [pr.name for pr in s.probes]
    check = series.acoustic_check(t, p[:, names.index("P2")], s.fluid.rho0, s.c0, s.plate.velocity,
                                    s.plate.width / 2)
    return dict(acoustic_ratio=check.ratio, overshoot=check.overshoot, p2_peak_bar=check.peak / 1e5)


class HardCase(cases.Case):
    """A scene variant: the fixed overrides `settings` on `scene`, `what` makes it hard, and
    `measure` turning a run into metrics."""

    name = ""
    scene = "plate2d"
    settings: tuple[str, ...] = ()
    what = ""

    def overrides(self) -> list[str]:
        return list(self.settings)

    def load(self, dx: float | None):
        """The variant at spacing dx (None: the scene's)."""
        return self.load_scene([f"resolution.dx={dx}"] if dx is not None else [])

    def run(self, dx: float | None) -> Outcome:
        s = self.load(dx)
        start = time.perf_counter()
        metrics, status, steps = self.measure(s)
        wall = time.perf_counter() - start
        out = Outcome(self.name, self.overrides(), s.resolution.dx, status, steps, wall, metrics)
        out.summary = self.describe(metrics) if status == "complete" else status
        return out

    def measure(self, s):
        sim, t, p, status = _run(s)
        return _impact_metrics(s, t, p), status, sim.step_count

    def describe(self, m) -> str:
        return (f"acoustic mean {m['acoustic_ratio']:.3f} of theory, overshoot {m['overshoot']:.2f}, "
                f"P2 peak {m['p2_peak_bar']:.2f} bar")


class SoundSpeed1480(HardCase):
    name = "c0-1480"
    # dt falls as 1/c0 while Shepard runs every 10 steps, so at C = 0.1 the filter acts 4x
    # as often per second as at 350 m/s and damps the plateau; C = 0.2 keeps its rate near
    # the seed's. 4 ms is 50 transits of sound across the half plate.
    settings = ("fluid.c0=1480", "time.cfl=0.2", "time.end=0.004")
    what = "physical sound speed with the plate at 4 m/s (the seed's scheme was unstable above 350 m/s)"


class FastIntoAerated(HardCase):
    name = "v7-aeration-1.6"
    settings = ("plate.velocity=7", "fluid.aeration=0.016", "fluid.c0=86")
    what = "V = 7 m/s into 1.6 % aeration: c0 = 86 m/s, Mach 0.08, the matrix's hardest impact"


class FastSchemeIntoAerated(HardCase):
    name = "verlet-c0.3-v7-aeration-1.6"
    # the fast setting (docs/accuracy.md, The fast setting: the whole 2D impact in under a minute) on the hardest
    # impact: Verlet is neutrally stable where Euler grows, so it may take steps 3x the seed's
    settings = ("time.scheme=verlet", "time.cfl=0.3", *FastIntoAerated.settings)
    what = "the fast setting, Verlet at C = 0.3 (3x the seed's step), on the hardest impact (V = 7, 1.6 %)"


class RiemannWallIntoAerated(HardCase):
    name = "riemann-wall-v7-aeration-1.6"
    # the plate's ghosts at the plate's velocity with the wall's Riemann pressure, the scheme
    # that meets the overshoot goal in all twelve cases, through the hardest impact
    settings = ("boundary.plate_ghost_velocity=plate", "boundary.plate_ghost_pressure=riemann",
                *FastIntoAerated.settings)
    what = "the Riemann wall on the plate's ghosts (docs/accuracy.md, The Riemann wall) on the hardest impact"


class SeedStart(HardCase):
    name = "seed-start-gap-0.1"
    settings = ("plate.gap=0.1", "time.end=0.035")
    what = "the plate starts 0.1 m above the water, as in the seed: the tank must stay still until contact"

    def measure(self, s):
        # the water feels the plate's mirror ghosts once the face is within 2h of it
        quiet_until = (s.plate.gap - 2 * s.h) / s.plate.velocity
        still = {}

        def watch(sim):
            if sim.time <= quiet_until:
                still["speed"] = float(np.linalg.norm(sim.state()["velocity"], axis=1).max())
                still["time"] = sim.time

        sim, t, p, status = _run(s, every=20, watch=watch)
        p2 = p[:, [pr.name for pr in s.probes].index("P2")]
        contact = s.plate.gap / s.plate.velocity  # when the face reaches the still surface
        k = int(np.argmax(p2))
        return dict(quiet_until_s=quiet_until, max_speed_before=still.get("speed", float("nan")),
                    p2_peak_bar=float(p2[k]) / 1e5, p2_peak_after_contact_s=float(t[k]) - contact), \
            status, sim.step_count

    def describe(self, m) -> str:
        # Not the acoustic check: the mirror ghosts start compressing the surface while the
        # face is still within h of it, so there is no sharp contact to time it from.
        return (f"max speed {m['max_speed_before']:.2g} m/s until the plate is 2h above the water "
                f"(t = {m['quiet_until_s'] * 1e3:.1f} ms); P2 peak {m['p2_peak_bar']:.2f} bar, "
                f"{m['p2_peak_after_contact_s'] * 1e3:+.2f} ms from the geometric contact")


class ThinPlate(HardCase):
    name = "thin-plate-submerged"
    # 0.012 m is under the kernel support (2h = 0.026 m at dx = 0.01). Starting 0.2 m under
    # the surface puts 0.19 m of water on the top face; the plate is then driven down.
    settings = ("plate.gap=-0.2", "plate.velocity=1", "time.end=0.05")
    what = "a plate thinner than the kernel support with water on its top face: no water may pass through"

    def measure(self, s):
        centre, half, thickness = s.plate_centre[0], s.plate_half_size[0], s.plate.thickness
        last: dict[str, np.ndarray] = {}
        crossings: list[int] = []

        def watch(sim):  # every 5 steps: relative travel well under dx
            x = sim.state()["position"]
            over = np.abs(x[:, 0] - centre) < half
            side = np.sign(x[:, 1] - (s.plate_bottom(sim.time) + thickness / 2))
            if last:
                crossings.extend(np.flatnonzero(over & last["over"] & (side != last["side"])).tolist())
            last.update(over=over, side=side)

        sim, t, p, status = _run(s, every=5, watch=watch)
        x = sim.state()["position"]
        top = s.plate_bottom(sim.time) + thickness
        on_top = (np.abs(x[:, 0] - centre) < half) & (x[:, 1] > top) & (x[:, 1] < top + 2 * s.h)
        return dict(crossings=len(crossings), particles_on_top=int(on_top.sum()),
                    bottom_wet_fraction=float(np.mean(p[len(p) // 2:] != 0))), status, sim.step_count  # dry reads 0

    def describe(self, m) -> str:
        return (f"{m['crossings']} crossings; {m['particles_on_top']} particles within 2h over the top face "
                f"at the end; bottom probes wet {100 * m['bottom_wet_fraction']:.0f} % of the second half")


class Splash(HardCase):
    name = "splash-retired"
    settings = ("plate.velocity=7", "tank.height=1.15", "time.end=0.025")
    what = "splash leaving a domain 0.15 m above the surface: retired and counted"

    def measure(self, s):
        sim, t, p, status = _run(s)
        frame = sim.frame()
        active = frame["active"].astype(bool)
        z = frame["position"][:, -1]
        return dict(retired=sim.counts()["retired"], inactive=int((~active).sum()),
                    active_above_top=int(np.sum(z[active] > s.tank.height))), status, sim.step_count

    def describe(self, m) -> str:
        return f"{m['retired']} particles retired ({m['active_above_top']} active ones above the domain)"


class StillTank(HardCase):
    name = "still-tank-2s"
    scene = "hydrostatic2d"
    settings = ("time.end=2.0",)
    what = "a still tank for 2 s of simulated time"

    def measure(self, s):
        start = s.fluid_lattice()
        surface = start[:, -1] == start[:, -1].max()
        sim, t, p, status = _run(s)
        st = sim.state()
        x = st["position"]
        walls = x[:, -1].min() >= 0 and np.all(x[:, :-1] >= 0) and np.all(x[:, :-1] <= s.tank_extent)
        errors = []
        for k, probe in enumerate(s.probes):
            expected = s.fluid.rho0 * s.fluid.gravity * (s.tank.water_depth - probe.position[-1])
            errors.append(p[t > 0.95 * s.time.end, k].mean() / expected - 1)
        return dict(surface_drift_dx=float(np.abs(x[surface, -1] - start[surface, -1]).max() / s.resolution.dx),
                    max_speed_over_sqrt_gh=float(np.linalg.norm(st["velocity"], axis=1).max()
                                                 / np.sqrt(s.fluid.gravity * s.tank.water_depth)),
                    inside_walls=float(walls), worst_pressure_error=float(max(errors, key=abs))), \
            status, sim.step_count

    def describe(self, m) -> str:
        return (f"surface moved {m['surface_drift_dx']:.3f} dx; max speed {100 * m['max_speed_over_sqrt_gh']:.2f} % "
                f"of sqrt(gH); probe pressure {100 * m['worst_pressure_error']:+.1f} % of rho0 g (H - z); "
                + ("no particle outside the walls" if m["inside_walls"] else "PARTICLES OUTSIDE THE WALLS"))


class Precision(HardCase):
    name = "f32-vs-f64"
    settings = ("time.end=0.002",)
    what = "f32 and f64 on cpu agree on the P2 peak"

    def measure(self, s):
        arch = backend.current().arch
        peaks, steps, status = [], 0, "complete"
        for fp in (32, 64):
            backend.init(arch, fp)
            sim, t, p, status = _run(s)
            peaks.append(float(p[:, [pr.name for pr in s.probes].index("P2")].max()))
            steps += sim.step_count
        backend.init(arch, 32)
        return dict(p2_peak_f32_bar=peaks[0] / 1e5, p2_peak_f64_bar=peaks[1] / 1e5,
                    relative_difference=abs(peaks[0] / peaks[1] - 1)), status, steps

    def describe(self, m) -> str:
        return (f"P2 peak {m['p2_peak_f32_bar']:.3f} bar (f32) against {m['p2_peak_f64_bar']:.3f} bar (f64): "
                f"{100 * m['relative_difference']:.2f} % apart")


CASES = {c.name: c for c in (SoundSpeed1480(), FastIntoAerated(), FastSchemeIntoAerated(), RiemannWallIntoAerated(),
                             SeedStart(), ThinPlate(), Splash(), StillTank(), Precision())}


def markdown(outcomes: list[Outcome]) -> str:
    header = ("case", "what is hard", "overrides", "dx (m)", "steps", "wall (s)", "result")
    rows = [(o.name, CASES[o.name].what, f"`{' '.join(o.overrides)}`", f"{o.dx:g}", str(o.steps),
             f"{o.wall_time:.0f}", o.summary) for o in outcomes]
    return "\n".join(markdown_table(header, rows)) + "\n"


CASES_DIR = "cases"  # DIR/cases: each case's outcome (JSON) and log


def case_outcome(name: str, dx: float | None, arch: str, keep_awake: str, fp: int = 32) -> dict:
    """One case in this process (the process of its cluster.call_job): the backend, then its run."""
    awake.start_backend(arch, fp, keep_awake)
    return CASES[name].run(dx).__dict__


def did_not_run(name: str, dx: float | None, message: str) -> Outcome:
    case = CASES[name]
    status = f"failed: {message}"
    return Outcome(name, case.overrides(), case.load(dx).resolution.dx, status, 0, 0.0, summary=status)


def run_cases(names: list[str], dx: float | None, out: Path, *, arch: str = "cpu", keep_awake: str = "off",
              scheduler: str = "local", jobs: int | None = None, cluster_config: str | Path | None = None,
              redo: bool = False, on_outcome=None) -> list[Outcome]:
    """Run the cases `names`, each in its own process on `scheduler` (cases.run_calls), `jobs`
    at a time (default 1; on slurm / pbs a worker per case); their outcomes in the order of
    `names`. An outcome kept in out/cases from an earlier run with the same inputs is taken as it
    is (unless redo). on_outcome(outcomes so far, the new one, kept) is called as each is made
    (kept False) or found (kept True)."""
    outcomes: list[Outcome | None] = [None] * len(names)

    def add(k: int, row: dict, kept: bool) -> None:
        outcomes[k] = Outcome(**row)
        if on_outcome is not None:
            on_outcome([o for o in outcomes if o is not None], outcomes[k], kept)

    calls = [(name, "taichi_sph.studies.hard_cases:case_outcome", dict(name=name, dx=dx, arch=arch,
                                                                       keep_awake=keep_awake)) for name in names]
    cases.run_calls("hard-cases", calls, out / CASES_DIR, redo=redo, cpu=arch == "cpu",
                    failed=lambda k, r: did_not_run(names[k], dx, r.message or "no outcome written").__dict__,
                    on_row=add,
                    scheduler=scheduler, workers=jobs, cluster_config=cluster_config)
    return outcomes


def add_parser(subparsers) -> None:
    q = subparsers.add_parser("hard-cases", help="run the stability hard cases and tabulate their results")
    q.add_argument("--dx", type=float, default=None, help="particle spacing for every case (default: each scene's)")
    q.add_argument("--only", nargs="+", metavar="NAME", help=f"run only these: {', '.join(CASES)}")
    q.add_argument("--out", default="renders/hard_cases", help="folder for hard_cases.md and .json")
    cases.add_options(q, "1, as the table reports each case's wall time", redo="outcome is already in DIR/cases",
                      fp=False)


def cmd_hard_cases(args) -> int:
    names = args.only or list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise UsageError(f"--only {' '.join(unknown)}: unknown case; expected some of {', '.join(CASES)}")
    if args.dx is not None and not args.dx > 0:
        raise UsageError(f"--dx {args.dx}: expected a positive spacing in metres")
    cases.check_options(args)
    for n in names:
        CASES[n].load(args.dx)  # every scene variant validated before anything runs
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    def ended(outcomes: list[Outcome], o: Outcome, kept: bool) -> None:
        print(f"{o.name}: {o.summary} ({o.steps} steps, {o.wall_time:.0f} s)"
              + ("  (kept from an earlier run; --redo reruns it)" if kept else ""), flush=True)
        (out / "hard_cases.md").write_text(markdown(outcomes))  # after each case: nothing lost
        (out / "hard_cases.json").write_text(json.dumps([o.__dict__ for o in outcomes], indent=1, default=float))

    try:
        outcomes = run_cases(names, args.dx, out, arch=args.arch, keep_awake=args.keep_awake,
                             scheduler=getattr(args, "scheduler", "local"), jobs=getattr(args, "jobs", None),
                             cluster_config=getattr(args, "cluster_config", None), redo=getattr(args, "redo", False),
                             on_outcome=ended)
    except KeyboardInterrupt:
        print("hard-cases: interrupted; run it again to finish (the outcomes already made are kept)", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = [o.name for o in outcomes if o.status != "complete"]
    print(f"wrote {out / 'hard_cases.md'}" + (f"; blew up: {', '.join(failed)}" if failed else ""))
    return 3 if failed else 0
