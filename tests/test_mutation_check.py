"""tests/mutation_check.py (docs/mutation.md) plants each of its mutations by exact text: every
pattern, the canary's too, must still be found exactly once in the tree, so a refactor that moves
a physics term fails here, in seconds, rather than an hour into the check."""

import subprocess
import sys

import pytest
from conftest import ROOT


@pytest.mark.quick
def test_every_mutation_pattern_is_found_once_in_the_tree():
    done = subprocess.run([sys.executable, "tests/mutation_check.py", "--check"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "and the canary: every pattern found once" in done.stdout
