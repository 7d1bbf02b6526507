"""Shared fixtures: backends to parametrise over, and small scenes.

cpu always runs; vulkan runs where a Vulkan driver is (CI installs Mesa's lavapipe);
cuda and metal are skipped with the reason when absent.
"""

import os
from pathlib import Path

import pytest

from taichi_sph.platform import backend

# The suite runs without the CPU spinners of --keep-awake (tests/test_awake.py starts its own):
# two test processes side by side (pytest -n 2) would each spin on the other's cores.
os.environ.setdefault("TAICHI_SPH_KEEP_AWAKE", "off")
ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
# `python -c WITHOUT_DASK ARGS...` runs the command line as the base install does, the cluster
# extra absent: an import hook makes dask, distributed and dask_jobqueue unimportable
WITHOUT_DASK = ("import sys\n"
                "class NoDask:\n"
                "    def find_spec(self, name, path=None, target=None):\n"
                "        if name.split('.')[0] in ('dask', 'distributed', 'dask_jobqueue'):\n"
                "            raise ModuleNotFoundError(f'No module named {name!r}')\n"
                "sys.meta_path.insert(0, NoDask())\n"
                "from taichi_sph import cli\n"
                "sys.exit(cli.main(sys.argv[1:]))\n")
ALL_ARCHES = ("cpu", "vulkan", "cuda", "metal")
# The backends of the `arch` fixture with the cpu one in the quick tier (`pytest -m quick`):
# @pytest.mark.parametrize("arch", QUICK_ON_CPU, indirect=True) on a test that takes `arch`.
QUICK_ON_CPU = [pytest.param("cpu", marks=pytest.mark.quick), *ALL_ARCHES[1:]]
_available: dict[str, bool] = {}


def arch_available(arch: str) -> bool:
    if arch not in _available:
        _available[arch] = backend.available(arch)
    return _available[arch]


def use_backend(arch: str, fp: int = 32):
    if not arch_available(arch):
        pytest.skip(f"backend {arch!r} is not available on this machine")
    return backend.init(arch, fp)


@pytest.fixture(params=ALL_ARCHES)
def arch(request):
    """Every backend: the test runs once per backend present here."""
    use_backend(request.param)
    return request.param


@pytest.fixture
def cpu():
    return use_backend("cpu")


def assert_resumes_bit_for_bit(s, sim, want, out, at_step: int, overrides, monkeypatch) -> None:
    """Run scene `s` on `sim` into `out`, interrupted at step `at_step` (runner.INTERRUPT_ENV),
    resume it there, and hold its time axis and every probe series to `want`'s (a read_run of
    the uninterrupted run) to the bit."""
    import numpy as np

    from taichi_sph.io import runner
    from taichi_sph.io.hdf5 import read_run

    monkeypatch.setenv(runner.INTERRUPT_ENV, str(at_step))
    with pytest.raises(runner.Interrupted):
        runner.run(s, out, progress=False, sim=sim, overrides=list(overrides))
    monkeypatch.delenv(runner.INTERRUPT_ENV)
    runner.run(s, out, resume=True, progress=False, sim=sim)
    got = read_run(out)
    np.testing.assert_array_equal(got.time, want.time)
    for name in want.probes:
        np.testing.assert_array_equal(got.probes[name], want.probes[name], err_msg=name)

