"""The package's version, on the ground floor: the run files record it (io/hdf5.py), the command
line prints it, validate stamps its records; taichi_sph/__init__.py re-exports it."""

__version__ = "0.1.0"
