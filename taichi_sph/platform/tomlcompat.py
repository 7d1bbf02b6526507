"""tomllib: the standard library's TOML reader (Python >= 3.11), or its backport tomli (3.10).

The one place that chooses, so that the scene loader, the catalogue and the studies read TOML
alike without importing each other.
"""

import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["tomllib"]
