"""Mutation check: does each physics term have a test that fails when the term is wrong?

    .venv/bin/python tests/mutation_check.py                 # every mutation, the default tests
    .venv/bin/python tests/mutation_check.py --list          # the mutations, and nothing run
    .venv/bin/python tests/mutation_check.py --check         # every pattern still found? (seconds)
    .venv/bin/python tests/mutation_check.py --only viscosity-sign,eos-exponent
    .venv/bin/python tests/mutation_check.py --tests "tests/test_viscosity.py -k striped"

The working tree (the files git tracks or would track, as they are on disk) is copied to a
temporary directory; the repository itself is never written. Each mutation replaces exact
text in the copy, runs the chosen tests there, and restores the file. A mutation whose text
is not found, or is found more than once, stops the check before any test runs: the
pattern names what to update after a refactor. Before the mutations:

* a canary (an ImportError raised from the copy's taichi_sph/__init__.py) must break
  collection: proof that the copy, not the editable install of the repository that .venv
  points at, is what the tests import (PYTHONPATH is set to the copy);
* the unmutated copy must pass the chosen tests, else a failure would mean nothing.

It prints a Markdown table (mutation, file, what changed, caught, by which tests, seconds)
after a header with the date, commit, machine and command. Exit status: 0 when every
mutation was caught, 1 when one survived, 2 when the check itself could not run.

Not collected by pytest (no test_ prefix): a run takes about a minute per mutation.
"""

import argparse
import dataclasses
import datetime
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the accurate preset's terms need test_delta_sph (Fourtakas), test_integrators (symplectic) and
# test_numerics_presets (Riemann dissipation); its 1 s still tank is left out (minutes on two
# cores), the others caught each of those mutations (docs/mutation.md)
DEFAULT_TESTS = ("tests/test_kernel.py tests/test_physics.py tests/test_viscosity.py tests/test_plate_ghosts.py "
                 "tests/test_shepard.py tests/test_delta_sph.py tests/test_integrators.py "
                 "tests/test_numerics_presets.py "
                 "--deselect tests/test_numerics_presets.py::test_accurate_still_tank_stays_hydrostatic")
CANARY = "mutation-check canary: the copy's taichi_sph was imported"
FLUID, EOS, KERNEL, BOUNDARY, INTEGRATORS = (f"taichi_sph/sph/{name}.py"
                                             for name in ("fluid", "eos", "kernel", "boundary", "integrators"))


@dataclasses.dataclass(frozen=True)
class Edit:
    path: str  # relative to the repository root
    old: str  # exact text, found exactly once
    new: str


@dataclasses.dataclass(frozen=True)
class Mutation:
    name: str
    what: str  # what changed, for the table
    edits: tuple[Edit, ...]


MUTATIONS = (
    Mutation("pressure-sign", "momentum: -(p_i + p_j)/(rho_i rho_j) grad W with its sign flipped",
             (Edit(FLUID, "return -((p_i + p_j) * inv_rho_i", "return ((p_i + p_j) * inv_rho_i"),)),
    Mutation("pressure-drop-pj", "momentum: p_j dropped from (p_i + p_j)",
             (Edit(FLUID, "return -((p_i + p_j) * inv_rho_i", "return -((p_i + 0.0 * p_j) * inv_rho_i"),)),
    Mutation("continuity-sign", "continuity: sign of m u_ij . grad W flipped",
             (Edit(FLUID, "return f * u_ij.dot(x_ij)", "return -f * u_ij.dot(x_ij)"),)),
    Mutation("viscosity-sign", "Morris viscous term added with the opposite sign",
             (Edit(FLUID, "return (nu * (inv_rho_i + inv_rho_j)", "return -(nu * (inv_rho_i + inv_rho_j)"),)),
    Mutation("viscosity-drop", "Morris viscous term compiled out whatever the viscosity",
             (Edit(FLUID, "self.viscous = f.viscosity > 0", "self.viscous = False"),)),
    # the kernels' Tait only: the host's numpy twins (initial state, frames) keep the right one
    Mutation("eos-exponent", "Tait in the kernels: (rho/rho0)^5 in place of ^7 (the gamma = 7 fast path)",
             (Edit(EOS, "p = r2 * r2 * (rho * b_over_rho0) * r2 - b", "p = r2 * (rho * b_over_rho0) * r2 - b"),)),
    Mutation("eos-b", "Tait in the kernels: B = c0^2 rho0, the division by gamma dropped",
             (Edit(EOS, "return c0 ** 2 * rho0 / gamma\n", "return c0 ** 2 * rho0\n"),)),
    Mutation("kernel-2d-constant", "Wendland a_2 = 7/(pi h^2) (support h) in place of 7/(4 pi h^2)",
             (Edit(KERNEL, "return 7.0 / (4.0 * math.pi * h ** 2)", "return 7.0 / (math.pi * h ** 2)"),)),
    Mutation("ghost-position", "tank ghost placed on its source, not mirrored in the wall",
             (Edit(BOUNDARY, "g[a] = 2.0 * wall[a] - x[a]", "g[a] = x[a]"),)),
    Mutation("ghost-normal-velocity", "tank ghost's normal velocity copied, not negated",
             (Edit(BOUNDARY, "v[a] = -u[a]", "v[a] = u[a]"),)),
    Mutation("plate-ghost-normal-velocity", "plate ghost's mirrored normal velocity 2 V - u replaced by u",
             (Edit(BOUNDARY, "v[a] = 2.0 * wall_velocity - u[a]", "v[a] = u[a]"),)),
    Mutation("shepard-self-term", "Shepard filter: the self term W(0) left out of both sums (both schedules)",
             (Edit(FLUID, "self.kernel_sum[k] = w0\n", "self.kernel_sum[k] = 0.0\n"),
              Edit(FLUID, "self.volume_sum[k] = w0 * self.p.inv_density_s[k]", "self.volume_sum[k] = 0.0"),
              Edit(FLUID, "self.set_filtered_density(k, w0 + kernel_sum, w0 * self.p.inv_density_s[k] + volume_sum)",
                   "self.set_filtered_density(k, kernel_sum, volume_sum)"))),
    # the accurate preset's terms (numerics.preset = "accurate", docs/accuracy.md)
    Mutation("fourtakas-correction-sign", "Fourtakas diffusion: the hydrostatic gap G z_ij added, not subtracted",
             (Edit(FLUID, "gap -= hydrostatic_gradient * x_ij", "gap += hydrostatic_gradient * x_ij"),)),
    Mutation("riemann-dissipation-sign", "Riemann dissipation: beta rho_bar (u_L - u_R) added with the opposite sign",
             (Edit(FLUID, "return ti.select(skip, 0.0, beta * rho_bar",
                   "return -ti.select(skip, 0.0, beta * rho_bar"),)),
    Mutation("riemann-wall-sign", "Riemann wall: p* = p - rho c0 w in place of p + rho c0 w (plate and tank)",
             (Edit(FLUID, "wall = p + rho * ", "wall = p - rho * "),)),
    # the ti.funcs only (the text before each numpy twin makes the pattern unique)
    Mutation("symplectic-predict-density", "symplectic predictor in the kernels: rho advanced by dt, not dt / 2",
             (Edit(INTEGRATORS, "rho + half * drho\n\n\ndef symplectic_predict_np",
                   "rho + 2.0 * half * drho\n\n\ndef symplectic_predict_np"),)),
    Mutation("symplectic-correct-sign", "symplectic corrector in the kernels: eps = +drho/rho dt, the density "
             "moved against its rate",
             (Edit(INTEGRATORS, "eps = -drho_half / rho_half * dt\n    return x + 0.5 * (u + u1) * dt, u1, "
                                "rho * (2.0 - eps) / (2.0 + eps)\n\n\ndef symplectic_correct_np",
                   "eps = drho_half / rho_half * dt\n    return x + 0.5 * (u + u1) * dt, u1, "
                   "rho * (2.0 - eps) / (2.0 + eps)\n\n\ndef symplectic_correct_np"),)),
)


class CheckError(RuntimeError):
    """The check itself cannot run (a pattern not found, a canary not seen, a failing baseline)."""


@dataclasses.dataclass
class Outcome:
    rc: int
    failed: list[str]
    seconds: float
    output: str


def copy_tree(dest: Path) -> None:
    """The files git tracks or would track (not ignored), as they are on disk now."""
    listing = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                             check=True, capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, listing):
        src = ROOT / rel
        if src.is_file():  # a path still in the index but moved on disk is skipped
            target = dest / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


def replaced(text: str, edit: Edit, mutation: str) -> str:
    count = text.count(edit.old)
    if count != 1:
        found = "not found" if count == 0 else f"found {count} times (expected once)"
        raise CheckError(f"mutation {mutation!r}: pattern {edit.old!r} {found} in {edit.path}; "
                         f"update the pattern in tests/mutation_check.py to the file's current text")
    return text.replace(edit.old, edit.new)


def mutated_files(copy: Path, mutation: Mutation) -> dict[Path, tuple[str, str]]:
    """{file: (original text, mutated text)} for the mutation's edits, checked, nothing written."""
    files: dict[Path, tuple[str, str]] = {}
    for edit in mutation.edits:
        path = copy / edit.path
        if not path.is_file():
            raise CheckError(f"mutation {mutation.name!r}: file {edit.path} does not exist")
        original, text = files.get(path, (path.read_text(),) * 2)
        files[path] = (original, replaced(text, edit, mutation.name))
    return files


def run_tests(copy: Path, pytest_args: list[str], timeout: float) -> Outcome:
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    command = [sys.executable, "-m", "pytest", "-q", "-rfE", "-p", "no:cacheprovider", *pytest_args]
    start = time.perf_counter()
    try:
        done = subprocess.run(command, cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
        rc, output = done.returncode, done.stdout + done.stderr
    except subprocess.TimeoutExpired as exc:
        rc, output = -1, f"timed out after {timeout:g} s\n{exc.stdout or ''}"
    seconds = time.perf_counter() - start
    failed = [m.group(2).removeprefix("tests/") for m in re.finditer(r"^(FAILED|ERROR) (\S+)", output, re.M)]
    return Outcome(rc, failed, seconds, output)


def with_mutation(copy: Path, mutation: Mutation, pytest_args: list[str], timeout: float) -> Outcome:
    files = mutated_files(copy, mutation)
    try:
        for path, (_, text) in files.items():
            path.write_text(text)
        return run_tests(copy, pytest_args, timeout)
    finally:
        for path, (original, _) in files.items():
            path.write_text(original)


# breaks the package's import: the copy's tests must then fail to collect (its pattern is checked
# with the mutations', so --check sees it go stale too)
CANARY_MUTATION = Mutation("canary", "", (Edit("taichi_sph/__init__.py", "from taichi_sph.version import __version__\n",
                                               f'raise ImportError("{CANARY}")\n'),))


def check_canary(copy: Path, pytest_args: list[str]) -> None:
    outcome = with_mutation(copy, CANARY_MUTATION, ["--collect-only", *pytest_args], timeout=300)
    if outcome.rc == 0 or CANARY not in outcome.output:
        raise CheckError("the canary in the copy's taichi_sph/__init__.py did not break collection: the tests "
                         "import taichi_sph from somewhere else, so no mutation would be seen\n"
                         + outcome.output[-3000:])


def describe(outcome: Outcome) -> tuple[str, str]:
    """(caught, by which tests) for the table."""
    if outcome.rc == 0:
        return "**no**", "-"
    if outcome.rc == -1:
        return "yes (timeout)", "-"
    if not outcome.failed:
        return f"yes (pytest exit {outcome.rc})", "-"
    # one entry per test function, its failing parameter sets in brackets
    params: dict[str, list[str]] = {}
    for name in outcome.failed:
        base, _, param = name.partition("[")
        params.setdefault(base, [])
        if param:
            params[base].append(param.rstrip("]"))
    return "yes", "<br>".join(f"`{base}[{', '.join(p)}]`" if p else f"`{base}`" for base, p in params.items())


def header(pytest_args: list[str]) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "taichi_sph", "tests"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    state = f"{commit} (working tree with uncommitted changes)" if dirty else commit
    return "\n".join([
        f"- date: {datetime.date.today().isoformat()}",
        f"- commit: {state}",
        f"- machine: {platform.machine()} {platform.system()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}",
        f"- command: `{' '.join(['python', 'tests/mutation_check.py', *sys.argv[1:]])}`",
        f"- tests: `{' '.join(pytest_args)}`",
    ])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", action="append", default=[],
                        help="comma-separated mutation names (repeatable); default: all")
    parser.add_argument("--tests", default=DEFAULT_TESTS, help=f"pytest arguments (default: {DEFAULT_TESTS!r})")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per test run (default: 900)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--check", action="store_true",
                        help="check that every chosen mutation's pattern is found once in the tree, and exit")
    parser.add_argument("--keep", action="store_true", help="keep the temporary copy (its path is printed)")
    args = parser.parse_args(argv)

    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:30s} {', '.join(sorted({e.path for e in m.edits}))}: {m.what}")
        return 0
    names = [n for item in args.only for n in item.split(",") if n]
    known = {m.name: m for m in MUTATIONS}
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"--only {','.join(unknown)}: unknown mutation; expected one of {', '.join(known)}", file=sys.stderr)
        return 2
    chosen = [known[n] for n in names] if names else list(MUTATIONS)
    pytest_args = shlex.split(args.tests)

    copy = Path(tempfile.mkdtemp(prefix="taichi-sph-mutation-")) / "repo"
    try:
        copy_tree(copy)
        for m in (CANARY_MUTATION, *chosen):  # every pattern checked before anything runs
            mutated_files(copy, m)
        if args.check:
            print(f"{len(chosen)} mutation(s) and the canary: every pattern found once")
            return 0
        print(f"copy: {copy}", file=sys.stderr)
        check_canary(copy, pytest_args)
        baseline = run_tests(copy, pytest_args, args.timeout)
        if baseline.rc != 0:
            raise CheckError(f"the unmutated copy fails the chosen tests ({', '.join(baseline.failed) or baseline.rc});"
                             f" fix that first\n" + baseline.output[-3000:])
        print(f"baseline passed in {baseline.seconds:.0f} s", file=sys.stderr)
        rows = []
        for m in chosen:
            outcome = with_mutation(copy, m, pytest_args, args.timeout)
            caught, by = describe(outcome)
            print(f"{m.name}: {caught} ({outcome.seconds:.0f} s)", file=sys.stderr)
            files = ", ".join(sorted({f"`{e.path.removeprefix('taichi_sph/')}`" for e in m.edits}))
            rows.append(f"| {m.name} | {files} | {m.what} | {caught} | {by} | {outcome.seconds:.0f} |")
    except CheckError as exc:
        print(f"mutation check: {exc}", file=sys.stderr)
        return 2
    finally:
        if args.keep:
            print(f"kept: {copy}", file=sys.stderr)
        else:
            shutil.rmtree(copy.parent, ignore_errors=True)

    print(header(pytest_args))
    print(f"- baseline (unmutated copy): passed in {baseline.seconds:.0f} s\n")
    print("| mutation | file | what changed | caught | by which tests | time (s) |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))
    survivors = [r for r in rows if "| **no** |" in r]
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
