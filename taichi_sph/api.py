"""The Python API: load a scene, run it, open a run file; the engine of `taichi-sph run`.

    import taichi_sph as sph

    scene = sph.load_scene("plate2d", {"resolution.dx": 0.04, "time.end": 0.002})
    run = sph.run(scene, out="renders/coarse.h5")
    run.time, run.probes["P2"]          # numpy, s and Pa (gauge)
    run.frames[-1].pressure             # read from the file when asked for
    run.report()["acoustic"]["ratio"]   # the dict of `taichi-sph report --json`
    sph.open("renders/coarse.h5")       # the same Run, from a finished or interrupted file

Every user error is a `taichi_sph.errors.UserError` (a subclass of it names the kind) with
the message the command line prints before exiting with status 2. A run that blows up raises
`BlowUp` and one interrupted (KeyboardInterrupt, SIGINT, SIGTERM) raises `Interrupted`, each
after closing the file with the reason; `open` reads that file.

Taichi starts once per process, on the first `run`. A later `run` with the same arch and fp
reuses it; one with another arch or fp resets Taichi (`ti.reset`: the fields of any earlier
simulation are gone, its run file is not) and starts the new backend. docs/api.md.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from taichi_sph.config import scene as scene_mod
from taichi_sph.config.scene import Scene
from taichi_sph.errors import UsageError, UserError
from taichi_sph.io import hdf5
from taichi_sph.platform import backend
from taichi_sph.sph.health import BlowUp
from taichi_sph.units import MS_PER_S

__all__ = ["load_scene", "run", "open", "Run", "Frame", "Frames", "Scene", "UserError", "BlowUp",  # noqa: F822
           "Interrupted"]  # Interrupted: from the module's __getattr__

Overrides = Mapping[str, Any]


def __getattr__(name: str) -> Any:
    # Interrupted lives with the run loop, which imports Taichi: loading a scene or reading a
    # file does not need it
    if name == "Interrupted":
        from taichi_sph.io.runner import Interrupted
        return Interrupted
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --------------------------------------------------------------------------- scenes


def _toml_value(key: str, value: Any) -> str:
    """A Python value as the TOML text `--set key=TEXT` would give (strings quoted, so that
    "true" stays a string)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        x = float(value) if isinstance(value, (float, np.floating)) else int(value)
        if isinstance(x, float) and not math.isfinite(x):
            return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        return repr(x)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(key, v) for v in value) + "]"
    raise UsageError(f"overrides[{key!r}] = {value!r}: expected a number, a string, a bool or a list of them")


def override_strings(overrides: Overrides | None) -> list[str]:
    """{"section.key": value} -> ["section.key=value", ...], as `--set` takes them."""
    if overrides is None:
        return []
    if not isinstance(overrides, Mapping):
        raise UsageError(f"overrides = {overrides!r}: expected a dict of \"section.key\": value, "
                         "e.g. {\"plate.velocity\": 5}")
    out = []
    for key, value in overrides.items():
        if not isinstance(key, str):
            raise UsageError(f"overrides key {key!r}: expected a string \"section.key\", e.g. \"plate.velocity\"")
        out.append(f"{key}={_toml_value(key, value)}")
    return out


def load_scene(name_or_path: str | Path, overrides: Overrides | None = None) -> Scene:
    """A validated Scene: a shipped scene's name (`taichi-sph scenes`) or a TOML file, with
    `overrides` {"section.key": value} applied as `--set` applies them (a later key wins; a
    numerics.preset among them replaces the file's numerics, the other keys win over it).
    Raises SceneError (a UserError) naming the key, the value and what was expected."""
    return scene_mod.load(name_or_path, override_strings(overrides))


def _overrides_of(scene: Scene) -> list[str]:
    """The `--set` strings that make `scene` from its own scene text: what a run file records
    for `taichi-sph run --resume` (probes cannot be overridden, so they are the text's)."""
    if not scene.text:
        raise UsageError("scene: a Scene without its scene text cannot be recorded for --resume; "
                         "load it with taichi_sph.load_scene")
    base = scene_mod.from_dict(scene_mod.tomllib.loads(scene.text), text=scene.text, source=scene.source,
                               base_dir=Path(scene.source).parent)
    given, plain = scene.flat(), base.flat()
    changed = [k for k in given if k != "source" and not _same(given[k], plain.get(k))]
    # the preset first: it replaces the numerics keys, and the explicit keys after it win
    changed.sort(key=lambda k: k != "numerics.preset")
    return [f"{k}={_toml_value(k, given[k])}" for k in changed if given[k] is not None]


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    except (TypeError, ValueError):
        return a == b


# --------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class Frame:
    """One particle frame of a run file (slot order, fluid only; SI units)."""

    index: int
    time: float  # s
    step: int
    position: np.ndarray  # (N, dim), m
    velocity: np.ndarray  # (N, dim), m/s
    density: np.ndarray  # (N,), kg/m^3
    pressure: np.ndarray  # (N,), Pa (gauge)
    active: np.ndarray  # (N,), 1 for a particle still in the domain, 0 for one retired


class Frames(Sequence[Frame]):
    """A run's particle frames, each read from the file when indexed (`frames[-1]`, a loop)."""

    def __init__(self, run_file: hdf5.RunFile):
        self._file = run_file

    def __len__(self) -> int:
        return len(self._file.frame_keys)

    def __getitem__(self, index):  # noqa: D105  (Sequence's contract: an int, or a slice giving a list)
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        k = range(len(self))[index]  # IndexError past either end, negative indices from the end
        raw = self._file.frame(k)
        return Frame(index=k, time=float(raw["time"]), step=int(raw["step"]), position=raw["position"],
                     velocity=raw["velocity"], density=raw["density"], pressure=raw["pressure"],
                     active=raw["active"])

    def __iter__(self) -> Iterator[Frame]:
        return (self[k] for k in range(len(self)))

    @property
    def times(self) -> np.ndarray:
        """Each frame's simulated time (s), without reading the particles."""
        return self._file.frame_times()


class Run:
    """A run file, read: what `taichi-sph report` reads, as numpy.

    `time` (s) and `probes` {name: Pa gauge} hold one sample per step; `frames` reads the
    particle frames on demand; `status` is "complete", "interrupted", "failed: <reason>" or
    "running" (a run still writing, or killed); `scene_values` every scene value by
    "section.key"; `attrs` the file's attributes (backend, precision, derived quantities)."""

    def __init__(self, path: str | Path):
        self._file = hdf5.read_run(path)

    @property
    def path(self) -> Path:
        return self._file.path

    @property
    def status(self) -> str:
        return str(self._file.attrs.get("status", "unknown"))

    @property
    def time(self) -> np.ndarray:
        return self._file.time

    @property
    def probes(self) -> dict[str, np.ndarray]:
        return self._file.probes

    @property
    def frames(self) -> Frames:
        return Frames(self._file)

    @property
    def scene_values(self) -> dict[str, Any]:
        return self._file.scene_values

    @property
    def attrs(self) -> dict[str, Any]:
        return self._file.attrs

    def report(self, threshold: float = 0.1, window_ms: float = 0.0, figures: bool = True) -> dict:
        """The dict `taichi-sph report FILE --json [--threshold T] [--window MS]` prints (a
        dam break's two figures are written beside the file, as the command does, unless
        figures=False)."""
        from taichi_sph.analysis.report import run_report

        window = window_ms / MS_PER_S
        if not (math.isfinite(window) and window >= 0):
            raise UsageError(f"window_ms = {window_ms!r}: expected a duration in milliseconds, 0 or more")
        if not (math.isfinite(threshold) and 0 < threshold < 1):
            raise UsageError(f"threshold = {threshold!r}: expected a fraction of the peak between 0 and 1")
        as_dict = run_report(self._file, threshold_fraction=threshold, window=window, figures=figures).as_dict()
        return json.loads(hdf5.to_json(as_dict))  # plain Python numbers, exactly as the JSON has them

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, status={self.status!r}, {len(self.time)} probe samples, " \
               f"{len(self.frames)} frames)"


def open(path: str | Path) -> Run:  # noqa: A001  (taichi_sph.open, as the API names it)
    """The Run of a run file, finished, interrupted or failed; OutputError (a UserError) for a
    file that is missing or is no taichi-sph run."""
    return Run(path)


def _precision(fp: Any) -> int:
    if isinstance(fp, bool) or fp not in backend.PRECISIONS:
        raise UsageError(f"fp = {fp!r}: expected 32 or 64")
    return int(fp)


def run(scene_or_name: Scene | str | Path, *, out: str | Path | None = None, overrides: Overrides | None = None,
        arch: str = "cpu", fp: int = 32, progress: bool = False, force: bool = True,
        keep_awake: str = "off") -> Run:
    """Simulate a scene to its time.end and return its Run.

    `scene_or_name`: a Scene (load_scene) or what load_scene takes, with `overrides` (only with
    a name or path). `out`: the HDF5 file (default renders/<scene name>.h5); an existing file
    is overwritten unless force=False. `arch` cpu | cuda | vulkan | metal | gpu, `fp` 32 or 64:
    never a silent fallback to another backend. `progress`: the command line's progress lines
    on stderr. `keep_awake`: as `--keep-awake` (default "off" here; "auto" on the command line).

    Raises a UserError before anything runs for a bad input; BlowUp or Interrupted after the
    file is closed with the reason."""
    if arch not in backend.ARCHES:
        raise UsageError(f"arch = {arch!r}: unknown backend; expected one of {', '.join(backend.ARCHES)}")
    fp = _precision(fp)
    if isinstance(scene_or_name, Scene):
        if overrides:
            raise UsageError("overrides: give them to load_scene, or pass a scene's name or path with overrides; "
                             "a loaded Scene is run as it is")
        scene, applied = scene_or_name, _overrides_of(scene_or_name)
    else:
        applied = override_strings(overrides)
        scene = scene_mod.load(scene_or_name, applied)
    path = Path(out) if out is not None else Path("renders") / f"{scene.info.name}.h5"
    hdf5.check_writable(path, force)
    from taichi_sph.io.runner import execute  # imports Taichi (not yet started: execute starts it)

    execute(scene, path, arch=arch, fp=fp, keep_awake=keep_awake, force=force, progress=progress,
            overrides=applied)
    return Run(path)
