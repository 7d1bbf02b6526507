"""What a row of `taichi-sph validate` is made of: its goal (Within, AtMost, AtLeast, Between),
the runs it reads (SceneRun, HardCaseRun), a SceneRun's result (RunResult) and the row itself
(Check).

Apart from the registry and the runner (studies/validate.py, which re-exports these names) so
that the built-in rows (studies/validate_checks.py) and the docs' blocks
(studies/validate_docs.py) can name them without importing the command that runs them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_sph.config import scene as scene_mod
from taichi_sph.io.hdf5 import RunFile
from taichi_sph.studies import cases
from taichi_sph.units import PERCENT

# --------------------------------------------------------------------------- goals


@dataclass(frozen=True)
class Within:
    """|value - target| <= tolerance * |target|."""

    target: float
    tolerance: float

    def met(self, value: float) -> bool:
        return abs(value - self.target) <= self.tolerance * abs(self.target) * (1 + 1e-12)  # 1.05 is within 5 %

    def __str__(self) -> str:
        return f"within {self.tolerance * PERCENT:g} % of {self.target:.4g}"


@dataclass(frozen=True)
class AtMost:
    limit: float

    def met(self, value: float) -> bool:
        return value <= self.limit

    def __str__(self) -> str:
        return f"at most {self.limit:.4g}"


@dataclass(frozen=True)
class AtLeast:
    limit: float

    def met(self, value: float) -> bool:
        return value >= self.limit

    def __str__(self) -> str:
        return f"at least {self.limit:.4g}"


@dataclass(frozen=True)
class Between:
    low: float
    high: float

    def met(self, value: float) -> bool:
        return self.low <= value <= self.high

    def __str__(self) -> str:
        return f"between {self.low:.4g} and {self.high:.4g}"


Goal = Within | AtMost | AtLeast | Between


# --------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class SceneRun(cases.Case):
    """A shipped scene (or .toml path) with `settings` (KEY=VALUE, as `--set`), run to a file."""

    scene: str
    settings: tuple[str, ...] = ()

    def overrides(self) -> list[str]:
        return list(self.settings)

    @property
    def name(self) -> str:
        """scene_<hash of the settings>: the run file's stem (the runs table lists the settings)."""
        digest = hashlib.sha1("\n".join(self.settings).encode()).hexdigest()[:8]
        return f"{Path(self.scene).stem}_{digest}"


@dataclass(frozen=True)
class HardCaseRun:
    """A case of studies.hard_cases (its name) at spacing dx (None: its scene's)."""

    case: str
    dx: float | None = None

    @property
    def stem(self) -> str:
        return f"hard_{self.case}" + (f"_dx{self.dx:g}" if self.dx is not None else "")


@dataclass
class RunResult:
    """A SceneRun once run: its validated Scene, the run file read back, its wall time (s,
    compilation included) and its status."""

    scene: scene_mod.Scene
    file: RunFile
    wall_s: float

    @property
    def status(self) -> str:
        return str(self.file.attrs.get("status"))

    def probe(self, name: str) -> np.ndarray:
        return self.file.probes[name]


RunSpec = SceneRun | HardCaseRun


@dataclass(frozen=True)
class Check:
    """One row of the validation (studies/validate.py's docstring says what each field holds)."""

    name: str
    level: str
    cases: tuple[RunSpec, ...]
    measure: Callable[..., float]
    goal: Goal | None
    claim: str
    unit: str = ""  # the value's unit in the table ("" for a ratio)
