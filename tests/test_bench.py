"""The benchmark runs at a tiny size and reports every field, consistently."""

import json
import subprocess
import sys

import pytest
from conftest import ROOT

FIELDS = ("case", "arch", "fp", "dx", "schedule", "fluid", "ghosts", "mean_neighbours", "steps", "compile_s",
          "warmup_steps", "wall_s",
          "steps_per_s", "particle_steps_per_s", "fastest_block_step_s", "fastest_block_particle_steps_per_s",
          "skin_over_dx", "steps_per_list_build",
          "phase_s", "phase_total_s", "phased_step_s",
          "host_peak_rss_mb", "device_field_mb", "device_bytes_per_particle", "cpus_kept_awake", "cpu_s_per_step")


def test_bench_json_has_every_field_and_phases_add_up():
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "bench", "--case", "plate2d", "--dx", "0.04",
                           "--steps", "30", "--warmup", "5", "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    for name in FIELDS:
        assert name in result, name
    assert result["fluid"] == 150 * 25 and result["ghosts"] > 0
    assert result["schedule"] == "striped"  # the cpu backend's default
    from taichi_sph.platform import awake
    # auto: spinners on a virtual machine's cpu backend if a start-up measurement finds they help
    assert result["cpus_kept_awake"] in ((0, awake.cpu_count()) if awake.wanted("auto", True) else (0,))
    assert result["particle_steps_per_s"] > 0 and result["steps"] == 30
    # --warmup 5 is extended until a fused and a split step have run the Shepard filter
    # (every 10 steps: steps 10 and 20), so no kernel compiles inside the timing
    assert result["warmup_steps"] == 21
    assert result["particle_steps_per_s"] == pytest.approx(result["fluid"] * result["steps"] / result["wall_s"])
    # the fastest block of 10 steps is no slower than the mean step
    assert 0 < result["fastest_block_step_s"] <= result["wall_s"] / result["steps"]
    assert result["fastest_block_particle_steps_per_s"] == pytest.approx(
        result["fluid"] / result["fastest_block_step_s"])
    # 2D, h = 1.3 dx: about pi (2.6)^2 = 21 neighbours in the bulk, fewer at the surface
    assert 12 < result["mean_neighbours"] < 24
    # the lists outlast a step (the default skin) and no more than the timed steps
    assert result["skin_over_dx"] > 0 and 1 < result["steps_per_list_build"] <= 2 * 30
    for phase in ("ghosts", "grid", "gather", "rates", "probes", "integrate", "host", "output"):
        assert result["phase_s"][phase] >= 0, phase
    assert result["phase_s"]["rates"] > 0
    # the phases account for the split run's wall time: nothing large goes unmeasured
    assert result["phase_total_s"] == pytest.approx(result["phased_step_s"], rel=0.10)


@pytest.mark.quick
def test_bench_refuses_an_unknown_case():
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "bench", "--case", "nonesuch"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2 and "nonesuch" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.quick
def test_bench_phases_are_the_steps_passes_in_order():
    from taichi_sph.sph.solver import STEP_PASSES
    from taichi_sph.studies.bench import PHASES

    assert tuple(p for p in PHASES if p in STEP_PASSES) == STEP_PASSES
    assert set(PHASES) - set(STEP_PASSES) == {"grid", "levels", "host", "output"}  # (levels: resolution.levels)


def test_bench_yardstick_json_gives_both_figures_and_their_ratio():
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "bench", "--case", "plate2d", "--dx", "0.04",
                           "--steps", "25", "--warmup", "5", "--yardstick", "--schedule", "full", "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert result["schedule"] == "full"
    for name in ("particle_steps_per_s", "fastest_block_particle_steps_per_s", "yardstick_particle_steps_per_s",
                 "yardstick_fastest_block_particle_steps_per_s", "yardstick_compile_s"):
        assert result[name] > 0, name
    assert result["over_yardstick"] == pytest.approx(
        result["particle_steps_per_s"] / result["yardstick_particle_steps_per_s"])
    assert result["fastest_block_over_yardstick"] == pytest.approx(
        result["fastest_block_particle_steps_per_s"] / result["yardstick_fastest_block_particle_steps_per_s"])
    assert result["cpu_s_per_step"] > 0 and result["yardstick_cpu_s_per_step"] > 0
    assert result["cpu_over_yardstick"] == pytest.approx(result["yardstick_cpu_s_per_step"] / result["cpu_s_per_step"])


@pytest.mark.quick
def test_bench_without_yardstick_leaves_its_fields_empty():
    from taichi_sph.studies.bench import BenchResult

    names = {"yardstick_compile_s", "yardstick_particle_steps_per_s", "yardstick_fastest_block_particle_steps_per_s",
             "over_yardstick", "fastest_block_over_yardstick", "yardstick_cpu_s_per_step", "cpu_over_yardstick"}
    defaults = {f.name: f.default for f in BenchResult.__dataclass_fields__.values() if f.name in names}
    assert defaults == dict.fromkeys(names)


def test_bench_profile_gives_the_kernel_profilers_table_of_the_step():
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "bench", "--case", "plate2d", "--dx", "0.04",
                           "--steps", "10", "--warmup", "5", "--profile", "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout[proc.stdout.index("{"):])
    table = result["kernel_profile"]
    # the fused step's loops over the 10 timed steps (one of them filtered: its own kernel),
    # not the split run's kernels
    assert "Kernel Profiler" in table and "_step_" in table and "range_for" in table
    assert " 9x " in table and " 1x " in table and "_pass_" not in table
