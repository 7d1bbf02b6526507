"""Command line: taichi-sph run | report | bench | render | view | sweep | matrix-report | study | hard-cases |
validate | cushion.

Every user error (bad scene, bad value, missing backend, unwritable output) ends with one
line on stderr naming the problem and exit status 2, never a traceback. A run that blows up
exits 3 with the reason (also recorded in the file); an interrupted run exits 130.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from taichi_sph.errors import EXIT_BLOWUP, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UsageError, UserError
from taichi_sph.platform import awake, backend
from taichi_sph.render import commands as render_commands
from taichi_sph.units import MS_PER_S
from taichi_sph.version import __version__


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-sph", description="WCSPH flat-plate slamming in Taichi")
    p.add_argument("--version", action="version", version=f"taichi-sph {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    def backend_args(q):
        backend.add_options(q)
        awake.add_option(q)

    run = sub.add_parser("run", help="simulate a scene and write an HDF5 file")
    run.add_argument("scene", nargs="?",
                     help="a shipped scene's name (taichi-sph scenes) or a TOML file (not needed with --resume)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a scene key, e.g. --set plate.velocity=5 (repeatable)")
    backend_args(run)
    run.add_argument("--out", help="output HDF5 file (default renders/<scene name>.h5)")
    run.add_argument("--force", action="store_true", help="overwrite an existing output file")
    run.add_argument("--resume", metavar="FILE.h5", help="continue a run from its last checkpoint")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    render_commands.add_run_options(run)

    rep = sub.add_parser("report", help="peak pressures and impulses of a run file")
    rep.add_argument("file", help="HDF5 run file")
    rep.add_argument("--json", action="store_true", help="machine-readable output")
    rep.add_argument("--threshold", type=float, default=0.1,
                     help="pulse bounds at this fraction of the peak (default 0.1)")
    rep.add_argument("--window", type=float, default=0.0, metavar="MS",
                     help="a dam break's wall probes: also the largest mean of their pressure over "
                          "this many milliseconds (default 0: none)")
    rep.add_argument("--plate-map", dest="plate_map", metavar="PNG",
                     help="draw the plate's pressure map at its peak (runs with output.plate_map)")
    rep.add_argument("--times", metavar="T1,T2,...",
                     help="a plate run's splash in the frames nearest these times (s) "
                          "(default: the scene's output.frame_times and the last frame)")
    rep.add_argument("--probes-plot", dest="probes_plot", metavar="PNG",
                     help="draw every probe's pressure series on one plot")
    bench = sub.add_parser("bench", help="speed of the step on this machine, split by phase")
    bench.add_argument("--case", default="plate2d", help="a shipped scene's name or a .toml path (default plate2d)")
    bench.add_argument("--dx", type=float, help="particle spacing (default: the scene's)")
    bench.add_argument("--steps", type=int, default=200, help="timed steps (default 200)")
    bench.add_argument("--warmup", type=int, default=20, help="untimed steps first (default 20)")
    bench.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scene key")
    bench.add_argument("--yardstick", action="store_true",
                       help="also time a plain WCSPH loop on the same lattice, alternating with the solver, "
                            "and give the ratio")
    bench.add_argument("--schedule", choices=("striped", "full"),
                       help="the pair schedule: each pair once in stripes, or from both sides "
                            "(default: striped on a CPU, full on a GPU)")
    bench.add_argument("--profile", action="store_true",
                       help="Taichi's kernel profiler over the timed steps: each parallel loop's count, "
                            "min, mean and max time (the profiler adds a little to every loop)")
    bench.add_argument("--json", action="store_true", help="machine-readable output")
    backend_args(bench)

    sub.add_parser("scenes", help="list the shipped scenes, a line each")

    render_commands.add_parsers(sub)
    from taichi_sph.studies import cushion_cases, hard_cases, matrix_report, study, sweep, validate
    sweep.add_parser(sub)
    hard_cases.add_parser(sub)
    matrix_report.add_parser(sub)
    study.add_parser(sub)
    validate.add_parser(sub)
    cushion_cases.add_parser(sub)
    return p


def cmd_run(args) -> int:
    from taichi_sph.config import scene as scene_mod
    from taichi_sph.io.hdf5 import check_writable, read_run
    from taichi_sph.io.runner import Interrupted, execute
    from taichi_sph.sph.solver import BlowUp

    overrides = list(args.set)
    if args.resume:
        if args.scene or overrides:
            raise UsageError("--resume takes the scene and overrides from the file; give no SCENE or --set")
        run_file = read_run(args.resume)
        if run_file.attrs.get("status") == "complete":
            raise UsageError(f"--resume {args.resume}: the run is already complete")
        overrides = json.loads(run_file.attrs.get("overrides", "[]"))
        source = run_file.scene_values.get("source") or run_file.attrs.get("scene_source")
        scene = scene_mod.from_dict(scene_mod.tomllib.loads(run_file.scene_text), overrides,
                                    text=run_file.scene_text, source=str(source),
                                    base_dir=Path(str(source)).parent if source else None)
        out = Path(args.resume)
        arch, fp = run_file.attrs["arch"], int(run_file.attrs["fp"])
    else:
        if not args.scene:
            raise UsageError("run: give a scene file (e.g. scenes/plate2d.toml) or --resume FILE.h5")
        # before the scene and the output: the first error the user made
        arch, fp = backend.check_arch(args.arch), backend.parse_fp(args.fp)
        scene = scene_mod.load(args.scene, overrides)
        out = Path(args.out) if args.out else Path("renders") / f"{scene.info.name}.h5"
        check_writable(out, args.force)
    try:
        summary = execute(scene, out, arch=arch, fp=fp, keep_awake=args.keep_awake, force=args.force,
                          resume=bool(args.resume), progress=not args.quiet, overrides=overrides,
                          make_hook=lambda sim: render_commands.hook_from_args(args, sim))
    except BlowUp as exc:
        print(f"taichi-sph: {exc}", file=sys.stderr)
        print(f"taichi-sph: {out} holds everything up to step {exc.step} and records the reason", file=sys.stderr)
        return EXIT_BLOWUP
    except Interrupted as exc:
        print(f"taichi-sph: interrupted ({exc})", file=sys.stderr)
        return EXIT_INTERRUPTED
    print("\n".join(summary.lines()))
    return 0


def cmd_report(args) -> int:
    from taichi_sph.analysis.report import acoustic_line, dambreak_lines, gas_piston_line, run_report, splash_lines
    from taichi_sph.io.hdf5 import read_run, to_json

    run_file = read_run(args.file)
    window = args.window / MS_PER_S
    if not (math.isfinite(window) and window >= 0):
        raise UsageError(f"--window {args.window}: expected a duration in milliseconds, 0 or more")
    # a dam break (no plate, dry floor): the front and the wall probes, and their two figures
    # beside the run file (the report command has no option for where figures go)
    times = _times(args.times, "--times") if args.times else None
    report = run_report(run_file, threshold_fraction=args.threshold, window=window, times=times)
    rows, acoustic, dam_break, plate_map = report.probes, report.acoustic, report.dam_break, report.plate_map
    figures, figure_error = report.figures, report.figure_error
    if args.plate_map and (plate_map is None or len(plate_map.time) == 0):
        raise UsageError(f"--plate-map: {args.file} holds no plate map; run the scene with "
                         "--set output.plate_map=[25,25] (3D) or [25] (2D)")
    if args.plate_map:
        from taichi_sph.analysis.plate_map import plot_plate_map
        plot_plate_map(plate_map, args.plate_map, title=f"{args.file}: bottom-face pressure")
    written = _report_figures(args, run_file)
    if args.json:
        print(to_json(dict(report.as_dict(), file=str(args.file))))
        return 0
    print(f"{args.file}: {run_file.attrs.get('status')}, {len(run_file.time)} probe samples")
    print(f"{'probe':>10} {'peak (bar)':>11} {'t_peak (s)':>11} {'seed impulse (Pa s)':>20} "
          f"{'integral (Pa s)':>16} {'impact peak (bar)':>18} {'t_impact (s)':>13}")
    for r in rows:
        impact = r.get("impact_peak_pa", float("nan")) / 1e5
        print(f"{r['probe']:>10} {r['peak_pa'] / 1e5:11.4f} {r['peak_time']:11.6f} "
              f"{r['impulse_seed_pa_s']:20.3f} {r['impulse_integral_pa_s']:16.3f} "
              f"{impact:18.4f} {r.get('impact_peak_time', float('nan')):13.6f}")
    if acoustic is not None:
        print(acoustic_line(acoustic))
    if report.gas_piston is not None:
        print(gas_piston_line(report.gas_piston))
    if plate_map is not None and len(plate_map.time):
        print(plate_map.summary())
    if report.splash:
        print(splash_lines(report.splash))
    for f in [args.plate_map] * bool(args.plate_map) + written:
        print(f"wrote {f}")
    if dam_break is not None:
        print("\n".join(dambreak_lines(dam_break)))
        for f in figures:
            print(f"wrote {f}")
        if figure_error:
            print(f"note: {figure_error}")
    return 0


def _times(text: str, option: str) -> list[float]:
    """'0,0.0096,0.028' -> [0.0, 0.0096, 0.028]: simulated times in seconds, each >= 0."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) and v >= 0 for v in values):
        raise UsageError(f"{option} {text}: expected simulated times in seconds, each >= 0, separated by commas, "
                         "e.g. 0,0.0096,0.028")
    return values


def _report_figures(args, run_file) -> list[str]:
    """report's --probes-plot figure; the paths written."""
    from taichi_sph.analysis import plate_figures
    return [str(plate_figures.plot_probes(run_file, args.probes_plot))] if args.probes_plot else []


def cmd_bench(args) -> int:
    from taichi_sph.io.hdf5 import to_json
    from taichi_sph.studies.bench import as_dict, run_bench

    if args.dx is not None and not args.dx > 0:
        raise UsageError(f"--dx {args.dx}: expected a positive spacing in metres")
    awake.start_backend(backend.check_arch(args.arch), backend.parse_fp(args.fp), args.keep_awake,
                        kernel_profiler=args.profile)
    result = run_bench(args.case, dx=args.dx, steps=args.steps, warmup=args.warmup, overrides=args.set,
                       yardstick=args.yardstick, schedule=args.schedule,
                       profile=args.profile)
    print(to_json(as_dict(result)) if args.json else "\n".join(result.lines()))
    return 0


def cmd_sweep(args) -> int:
    from taichi_sph.studies.sweep import cmd_sweep as sweep_command
    return sweep_command(args)


def cmd_study(args) -> int:
    from taichi_sph.studies.study import cmd_study as study_command
    return study_command(args)


def cmd_hard_cases(args) -> int:
    from taichi_sph.studies.hard_cases import cmd_hard_cases as hard_cases_command
    return hard_cases_command(args)


def cmd_matrix_report(args) -> int:
    from taichi_sph.studies.matrix_report import cmd_matrix_report as report_command
    return report_command(args)


def cmd_validate(args) -> int:
    from taichi_sph.studies.validate import cmd_validate as validate_command
    return validate_command(args)


def cmd_cushion(args) -> int:
    from taichi_sph.studies.cushion_cases import cmd_cushion as cushion_command
    return cushion_command(args)


def cmd_scenes(args) -> int:
    from taichi_sph.config import catalogue

    names = catalogue.names()
    width = max(len(n) for n in names)
    for name in names:
        print(f"{name:<{width}}  {catalogue.summary(catalogue.scene_dir() / (name + catalogue.SUFFIX))}")
    return 0


COMMANDS = {"run": cmd_run, "scenes": cmd_scenes, "report": cmd_report, "bench": cmd_bench,
            "sweep": cmd_sweep, "matrix-report": cmd_matrix_report, "study": cmd_study,
            "hard-cases": cmd_hard_cases, "validate": cmd_validate, "cushion": cmd_cushion,
            **render_commands.COMMANDS}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        code = COMMANDS[args.command](args)
    except UserError as exc:
        print(f"taichi-sph: error: {exc}", file=sys.stderr)
        code = EXIT_USAGE
    if code:
        raise SystemExit(code)
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    main()
