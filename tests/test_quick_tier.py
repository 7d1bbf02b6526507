"""The quick tier (`pytest -m quick`, docs/development.md) covers every test module: each
tests/test_*.py has at least one test that carries the `quick` marker.

pytest's own collection decides (a subprocess `pytest --collect-only -q -m quick`), so a marker
on the function, on one parametrisation (pytest.param(..., marks=pytest.mark.quick), conftest's
QUICK_ON_CPU) or on the module (pytestmark) all count, and a marker that pytest would not apply
does not. A module may be exempt only by name in EXEMPT, with its reason.
"""

import subprocess
import sys

import pytest
from conftest import ROOT

TESTS = ROOT / "tests"
EXEMPT: dict[str, str] = {}  # "test_x.py": "why it has no quick test"


def quick_modules() -> set[str]:
    """The test modules with at least one test selected by `-m quick`."""
    command = [sys.executable, "-m", "pytest", "--collect-only", "-q", "-m", "quick", "-p", "no:cacheprovider",
               str(TESTS)]
    proc = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    tail = (proc.stdout[-2000:] + proc.stderr[-2000:]).strip()
    assert proc.returncode == 0, f"collection of the quick tier failed (exit {proc.returncode}):\n{tail}"
    ids = [line for line in proc.stdout.splitlines() if "::" in line]
    assert ids, proc.stdout
    return {line.split("::")[0].rsplit("/", 1)[-1] for line in ids}


@pytest.mark.quick
def test_every_test_module_has_a_quick_test():
    modules = sorted(p.name for p in TESTS.glob("test_*.py"))
    assert "test_quick_tier.py" in modules and len(modules) > 40
    assert not set(EXEMPT) - set(modules), f"exempt but no such module: {sorted(set(EXEMPT) - set(modules))}"
    quick = quick_modules()
    missing = [m for m in modules if m not in quick and m not in EXEMPT]
    assert not missing, (f"{len(missing)} test module(s) without a test marked quick (@pytest.mark.quick, "
                         f"docs/development.md, 'The quick tier'): {', '.join(missing)}")
