"""The renderer's command-line parts, wired into taichi_sph.cli:

    taichi-sph render FILE.h5 [--out movie.mp4 | folder] [--fps] [--size WxH] [--range PMIN,PMAX]
                     [--mode contour|particles] [--stills t1,t2] [--plate-map] ...
    taichi-sph view SCENE [--set KEY=VALUE] [--arch] [--max-frames N] [--screenshot PNG] ...
    taichi-sph run ... --movie PATH.mp4 [--stills t1,t2] [--fps] [--size] [--range] ...

`add_parsers(subparsers)` adds render and view, `COMMANDS` maps them to their handlers
(args -> exit status), `add_run_options(run_parser)` adds the movie options to `run`, and
`hook_from_args(args, sim)` turns those into a MovieHook (or None). Option values are parsed
here, not by argparse, so a bad one ends in the CLI's one-line UsageError naming it.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from taichi_sph.platform import backend
from taichi_sph.render.errors import usage_error
from taichi_sph.render.options import (
    CAMERAS,
    COLOURINGS,
    MODES,
    FrameOptions,
    parse_fps,
    parse_height_range,
    parse_positive,
    parse_range_bar,
    parse_region,
    parse_size,
    parse_speed_range,
    parse_times,
)

DEFAULT_SIZE = "1280x720"
DEFAULT_FPS = "25"
# A value that starts with a minus sign but is a list of numbers: `--range -0.5,0.5`.
NUMBER_LIST = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?)*$")


def accept_negative_values(parser: argparse.ArgumentParser) -> None:
    """Let `--range -0.5,0.5` through as a value.

    argparse reads an argument that starts with '-' as an option unless it is one plain
    negative number (its parser's `_negative_number_matcher`), so `--range -0.5,0.5` ends in
    "expected one argument". No option of these commands looks like a number, so a
    comma-separated list of numbers can only be a value; this widens the parser's matcher to
    say so (the attribute is argparse's own, unchanged from Python 3.8 to 3.14; where it is
    missing, argparse is left as it is and `--range=-0.5,0.5` still works)."""
    if hasattr(parser, "_negative_number_matcher"):
        parser._negative_number_matcher = NUMBER_LIST


# -- parsers -------------------------------------------------------------------------------------------

def _frame_arguments(p: argparse.ArgumentParser, movie: bool = True) -> None:
    """The options that say how frames look (shared by render, view and run)."""
    p.add_argument("--size", default=DEFAULT_SIZE, metavar="WxH",
                   help=f"frame size in pixels (default {DEFAULT_SIZE}; odd sizes are rounded up to even)")
    if movie:
        p.add_argument("--fps", default=DEFAULT_FPS, help=f"movie frames per second (default {DEFAULT_FPS})")
    p.add_argument("--range", metavar="PMIN,PMAX",
                   help="pressure colour range in bar, e.g. -0.5,0.5 (default: each frame's own field, "
                        "symmetric about 0 when it holds tension, followed smoothly in a movie; "
                        "0 .. rho0 g H in a still tank)")
    p.add_argument("--speed-range", metavar="UMIN,UMAX", help="speed colour range in m/s (particles by speed)")
    p.add_argument("--mode", default="contour", help=f"{' | '.join(MODES)} (default contour)")
    p.add_argument("--colour", default="pressure", help=f"particle colours: {' | '.join(COLOURINGS)}")
    p.add_argument("--height-range", metavar="ZMIN,ZMAX",
                   help="height colour range in m above the still surface (particles by height; default "
                        "0 to a fifth of the plate's width)")
    p.add_argument("--camera", default="above",
                   help=f"3D particle views: {' | '.join(CAMERAS)} (default above; plate: from above, framed on "
                        "the plate and its splash)")
    p.add_argument("--region", metavar="X0,X1,Z0,Z1",
                   help="the plane shown, in m (default: around the plate, or the whole tank)")


def add_parsers(subparsers) -> None:
    """Add `render` and `view` to the CLI's subparsers."""
    r = subparsers.add_parser("render", help="re-render a run file's frames to a movie or PNGs, without simulating")
    r.add_argument("file", help="HDF5 run file (taichi-sph run --out)")
    r.add_argument("--out", help="movie file (.mp4) or a folder for PNG frames (default renders/<file stem>.mp4)")
    r.add_argument("--stills", metavar="T1,T2,...", help="also write PNG stills of the frames nearest these times (s)")
    r.add_argument("--arch", default="cpu", help="Taichi backend for rendering (default cpu)")
    r.add_argument("--plate-map", action="store_true",
                   help="render the plate's bottom-face pressure map over time (the map then, and each "
                        "point's peak so far) instead of the particle frames; the run must store "
                        "output.plate_map. Default --out renders/<file stem>_plate_map.mp4, and the frame "
                        "at the peak goes beside it as <stem>_peak.png")
    _frame_arguments(r)
    accept_negative_values(r)

    v = subparsers.add_parser("view", help="simulate a scene in a live window")
    v.add_argument("scene", help="scene TOML file")
    v.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set plate.velocity=5 (repeatable)")
    backend.add_options(v)
    v.add_argument("--max-frames", metavar="N", help="close after N frames (default: when the user quits)")
    v.add_argument("--screenshot", metavar="PNG", help="save the last frame shown to this PNG")
    _frame_arguments(v, movie=False)
    accept_negative_values(v)


def add_run_options(run_parser: argparse.ArgumentParser) -> None:
    """Add the movie options to `run` (see hook_from_args)."""
    g = run_parser.add_argument_group("movie while simulating")
    g.add_argument("--movie", metavar="PATH.mp4", help="write a movie of the run as it goes")
    g.add_argument("--stills", metavar="T1,T2,...",
                   help="PNG stills when the simulated time passes these times (s), named after --movie "
                        "(or --out): <stem>_t0.0100.png")
    g.add_argument("--movie-every", metavar="SECONDS",
                   help="simulated seconds between movie frames (default: time.end / 200)")
    _frame_arguments(g)
    accept_negative_values(run_parser)


# -- from arguments to objects ----------------------------------------------------------------------------

def frame_options(args) -> FrameOptions:
    """FrameOptions from parsed arguments (values checked; scene defaults filled in later)."""
    return FrameOptions(
        size=parse_size(args.size),
        mode=_choice("--mode", args.mode, MODES),
        colour_by=_choice("--colour", args.colour, COLOURINGS),
        camera=_choice("--camera", args.camera, CAMERAS),
        pressure_range=parse_range_bar(args.range) if args.range else None,
        speed_range=parse_speed_range(args.speed_range, "--speed-range") if args.speed_range else None,
        height_range=parse_height_range(args.height_range) if getattr(args, "height_range", None) else None,
        region=parse_region(args.region) if args.region else None)


def _choice(option: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise usage_error(f"{option} {value}: expected one of {', '.join(choices)}")
    return value


def hook_from_args(args, sim):
    """A MovieHook for `run --movie/--stills`, or None when neither was given.

    Call hook.close() after the run (also when it fails: the movie so far stays playable)."""
    from taichi_sph.render.movie import VIDEO_SUFFIXES, MovieHook

    movie = getattr(args, "movie", None)
    stills = parse_times(args.stills) if getattr(args, "stills", None) else ()
    if not movie and not stills:
        return None
    if movie and Path(movie).suffix.lower() not in VIDEO_SUFFIXES:
        raise usage_error(f"--movie {movie}: expected a movie file name ending in {', '.join(VIDEO_SUFFIXES)}")
    options = frame_options(args)
    every = parse_positive(args.movie_every, "--movie-every", "simulated seconds between frames") \
        if getattr(args, "movie_every", None) else None
    base = movie or getattr(args, "out", None) or getattr(args, "resume", None) or \
        Path("renders") / f"{sim.scene.info.name}.h5"
    return MovieHook(sim, movie, fps=parse_fps(args.fps), size=options.size, every_seconds=every,
                     stills=stills, options=options, still_base=base)


# -- handlers ----------------------------------------------------------------------------------------------

def cmd_render(args) -> int:
    options = frame_options(args)  # options first: a bad value is reported before Taichi loads
    backend.check_arch(args.arch)
    if args.plate_map:
        return _render_plate_map(args, options)
    out = Path(args.out) if args.out else Path("renders") / f"{Path(args.file).stem}.mp4"
    stills = parse_times(args.stills) if args.stills else ()
    fps = parse_fps(args.fps)
    from taichi_sph.render.movie import render_file

    result = render_file(args.file, out, fps=fps, size=options.size, stills=stills,
                         arch=args.arch, options=options, progress=True)
    print(f"{args.file}: {result['frames']} frames -> {result['out']}")
    for path in result["stills"]:
        print(f"  still: {path}")
    return 0


def _render_plate_map(args, options: FrameOptions) -> int:
    from taichi_sph.render.plate_map_view import render_plate_map_file

    out = Path(args.out) if args.out else Path("renders") / f"{Path(args.file).stem}_plate_map.mp4"
    stills = parse_times(args.stills) if args.stills else ()
    result = render_plate_map_file(args.file, out, fps=parse_fps(args.fps), size=options.size,
                                   pressure_range=options.pressure_range, stills=stills, arch=args.arch,
                                   progress=True)
    t, peak = result["peak"]
    print(f"{args.file}: {result['frames']} plate maps -> {result['out']}; highest {peak * 1e-5:.3f} bar "
          f"at t = {t:.6f} s")
    for path in result["stills"]:
        print(f"  still: {path}")
    return 0


def cmd_view(args) -> int:
    from taichi_sph.config import scene as scene_mod
    from taichi_sph.render.live import view

    options = frame_options(args)
    max_frames = None
    if args.max_frames is not None:
        if not str(args.max_frames).isdigit() or int(args.max_frames) < 1:
            raise usage_error(f"--max-frames {args.max_frames}: expected a whole number >= 1")
        max_frames = int(args.max_frames)
    if args.screenshot:
        shot = Path(args.screenshot)
        if shot.suffix.lower() != ".png":
            raise usage_error(f"--screenshot {shot}: expected a file name ending in .png")
        try:
            shot.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise usage_error(f"--screenshot {shot}: cannot create the folder {shot.parent} "
                              f"({exc.strerror or exc})") from None
    scene = scene_mod.load(args.scene, list(args.set))
    backend.init(backend.check_arch(args.arch), backend.parse_fp(args.fp))
    result = view(scene, size=options.size, options=options, max_frames=max_frames, screenshot=args.screenshot)
    print(f"{scene.info.name}: {result['frames']} frames, {result['steps']} steps, t = {result['time']:.6g} s")
    if args.screenshot:
        print(f"  screenshot: {args.screenshot}")
    return 0


COMMANDS = {"render": cmd_render, "view": cmd_view}
