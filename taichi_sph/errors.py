"""Exceptions shared by the command line and the modules it drives (kept free of imports, so
`python -m taichi_sph.cli` and `import taichi_sph.cli` see one class, not two)."""


class UsageError(Exception):
    """Bad user input on the command line; the CLI prints it as one line and exits 2."""
