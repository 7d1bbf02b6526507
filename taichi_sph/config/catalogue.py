"""The shipped scenes, found by name: `taichi-sph run plate2d` as well as a path to a file.

They install with the package (taichi_sph.scenes, from the repository's top-level scenes/),
so a scene name works from any directory after `pip install`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from taichi_sph.errors import SceneError
from taichi_sph.platform.tomlcompat import tomllib

SUFFIX = ".toml"


def scene_dir() -> Path:
    """The directory of the shipped scene files."""
    return Path(str(resources.files("taichi_sph.scenes")))


def names() -> list[str]:
    """The shipped scenes' names, sorted."""
    return sorted(p.stem for p in scene_dir().glob(f"*{SUFFIX}"))


def resolve(name_or_path: str | Path) -> Path:
    """A scene file: an existing path as given, else the shipped scene of that name."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    if path.suffix != SUFFIX and path.parent == Path("."):
        shipped = scene_dir() / f"{path.name}{SUFFIX}"
        if shipped.is_file():
            return shipped
    raise SceneError(f"scene {str(name_or_path)!r}: no such file and no shipped scene of that name; "
                     f"expected a .toml path or one of {', '.join(names())}")


def summary(path: Path) -> str:
    """The scene's one-line description ([scene] description), without loading the physics."""
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    return str(raw.get("scene", {}).get("description", ""))
