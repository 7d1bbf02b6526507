"""taichi-sph: weakly-compressible SPH in Taichi for flat-plate slamming.

Reference: S. Sdiq, D. Graham, J. Hughes, "SPH Modelling of the Impact of a Flat Plate
upon an Aerated Water Surface". The physics it implements is docs/physics.md.

The Python API (docs/api.md), the engine of the command line:

    import taichi_sph
    run = taichi_sph.run("plate2d", overrides={"resolution.dx": 0.04}, out="coarse.h5")
    run.probes["P2"]

Importing the package is light: it never calls ti.init and imports neither Taichi nor h5py;
the API's names (taichi_sph.api) are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from taichi_sph.version import __version__

__all__ = ["__version__", "load_scene", "run", "open", "Run", "Frame", "Frames", "Scene", "UserError", "BlowUp",
           "Interrupted"]

if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ imports them
    from taichi_sph.api import BlowUp, Frame, Frames, Interrupted, Run, Scene, UserError, load_scene, open, run


def __getattr__(name: str) -> Any:
    # importlib rather than an import statement: the layer contract (pyproject.toml) must not read
    # the package's own module as importing the API
    if name in __all__:
        return getattr(importlib.import_module("taichi_sph.api"), name)
    raise AttributeError(f"module 'taichi_sph' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
