"""The machine underneath: Taichi backends (no silent fallback), keeping a VM's CPUs awake, the
Dask cluster or local process pool that runs sets of cases (cluster.py, case_progress.py), and
the TOML reader of this Python (tomlcompat.py)."""
