"""The Python API (taichi_sph.load_scene / run / open, docs/api.md) against the command line."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

import taichi_sph
from taichi_sph.config import scene as scene_mod
from taichi_sph.errors import OutputError, SceneError, UsageError, UserError

COARSE = {"resolution.dx": 0.04, "time.end": 0.0015, "output.frame_every": 0.0005}


def cli(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def api_run(tmp_path_factory):
    return taichi_sph.run("plate2d", out=tmp_path_factory.mktemp("api") / "plate.h5", overrides=COARSE)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "plate.h5"
    cli("run", "plate2d", *[a for k, v in COARSE.items() for a in ("--set", f"{k}={v}")], "--out", str(out),
        "--quiet", "--keep-awake", "off")
    return out


@pytest.mark.quick
def test_importing_the_package_starts_nothing_heavy():
    code = ("import sys, taichi_sph; "
            "heavy = [m for m in ('taichi', 'h5py', 'matplotlib', 'numpy') if m in sys.modules]; "
            "print(heavy, sorted(taichi_sph.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith("[]"), out
    for name in ("load_scene", "run", "open", "Run", "UserError"):
        assert repr(name) in out
    assert (ROOT / "taichi_sph" / "py.typed").is_file()


def test_the_api_run_is_the_command_line_run(api_run, cli_run):
    """The same scene and keys through taichi_sph.run and `taichi-sph run`: the same probe series
    bit for bit (one machine, a deterministic solver), the same frames, the same report."""
    theirs = taichi_sph.open(cli_run)
    assert api_run.status == theirs.status == "complete"
    assert api_run.time.dtype == np.float64 and len(api_run.time) > 50
    np.testing.assert_array_equal(api_run.time, theirs.time)
    assert list(api_run.probes) == list(theirs.probes) == ["P1", "P2", "P3"]
    for name in api_run.probes:
        np.testing.assert_array_equal(api_run.probes[name], theirs.probes[name], err_msg=name)
    assert len(api_run.frames) == len(theirs.frames) == 4
    np.testing.assert_array_equal(api_run.frames[-1].pressure, theirs.frames[-1].pressure)
    # the file records the overrides as --set does, so `taichi-sph run --resume` rebuilds the scene
    assert json.loads(api_run.attrs["overrides"]) == json.loads(theirs.attrs["overrides"])
    report = json.loads(cli("report", str(cli_run), "--json").stdout)
    mine = api_run.report()
    assert mine.pop("file") == str(api_run.path) and report.pop("file") == str(cli_run)
    assert mine == report
    assert mine["acoustic"]["probe"] == "P2" and mine["acoustic"]["ratio"] > 0.5


def test_frames_are_read_lazily_and_indexed_as_a_sequence(api_run):
    frames = api_run.frames
    # the last frame is the state after the last step: one probe row per step before it
    assert frames[-1].index == 3 and frames[-1].step == len(api_run.time) and frames[-1].time >= 0.0015
    assert [f.index for f in frames[1:3]] == [1, 2]
    np.testing.assert_allclose(frames.times, [f.time for f in frames])
    first = frames[0]
    n = 150 * 25
    assert first.position.shape == (n, 2) and first.velocity.shape == (n, 2) and first.pressure.shape == (n,)
    assert first.step == 0 and np.all(first.active == 1)
    with pytest.raises(IndexError):
        frames[4]


def test_open_reads_an_interrupted_file(tmp_path, cpu):
    """An interruption (KeyboardInterrupt at step 30, deterministically, from the engine's per-step
    callback) leaves a file that open() reads: status, the probes up to the stop, a checkpoint."""
    from taichi_sph.io.runner import Interrupted, execute

    class StopAt:
        def __call__(self, sim):
            if sim.step_count == 30:
                raise KeyboardInterrupt

        def close(self):
            pass

    scene = taichi_sph.load_scene("plate2d", COARSE)
    out = tmp_path / "stopped.h5"
    with pytest.raises(Interrupted, match="step 30"):
        execute(scene, out, progress=False, make_hook=lambda sim: StopAt())
    run = taichi_sph.open(out)
    assert run.status == "interrupted"
    assert len(run.time) == 30 and run.time[-1] < scene.time.end
    assert len(run.frames) >= 1 and run.report(figures=False)["status"] == "interrupted"


@pytest.mark.quick
def test_bad_overrides_raise_the_command_lines_error(tmp_path):
    with pytest.raises(SceneError, match=r"plate\.velocity = -1: expected a number >= 0") as api:
        taichi_sph.load_scene("plate2d", {"plate.velocity": -1})
    proc = cli("run", "plate2d", "--set", "plate.velocity=-1", "--out", str(tmp_path / "x.h5"), check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1] == f"taichi-sph: error: {api.value}"
    with pytest.raises(SceneError, match=r"unknown key plate\.speed"):
        taichi_sph.run("plate2d", overrides={"plate.speed": 5}, out=tmp_path / "y.h5")
    with pytest.raises(UsageError, match=r"overrides\['plate.velocity'\] = \{.*expected a number"):
        taichi_sph.load_scene("plate2d", {"plate.velocity": {"v": 1}})
    with pytest.raises(UsageError, match="expected a dict"):
        taichi_sph.load_scene("plate2d", ["plate.velocity=5"])
    with pytest.raises(SceneError, match="no such file and no shipped scene"):
        taichi_sph.load_scene("no-such-scene")
    with pytest.raises(UsageError, match="arch = 'tpu': unknown backend"):
        taichi_sph.run("plate2d", arch="tpu", out=tmp_path / "z.h5")
    with pytest.raises(UsageError, match="fp = 16: expected 32 or 64"):
        taichi_sph.run("plate2d", fp=16, out=tmp_path / "z.h5")
    with pytest.raises(UsageError, match="give them to load_scene"):
        taichi_sph.run(taichi_sph.load_scene("plate2d"), overrides={"plate.velocity": 5})
    (tmp_path / "exists.h5").write_bytes(b"")
    with pytest.raises(OutputError, match="the file exists"):
        taichi_sph.run("plate2d", out=tmp_path / "exists.h5", force=False)
    with pytest.raises(OutputError, match="not-there.h5: cannot be opened"):
        taichi_sph.open(tmp_path / "not-there.h5")
    assert not list(tmp_path.glob("[xyz].h5"))  # refused before anything was written
    assert issubclass(SceneError, UserError) and issubclass(OutputError, UserError)


def test_a_loaded_scene_records_the_overrides_that_rebuild_it():
    wanted = {"numerics.preset": "accurate", "resolution.dx": 0.04, "time.cfl": 0.2, "output.plate_map": [25],
              "fluid.c0": "brennen", "fluid.aeration": 0.0078}
    scene = taichi_sph.load_scene("plate2d", wanted)
    from taichi_sph.api import _overrides_of
    rebuilt = scene_mod.load("plate2d", _overrides_of(scene))
    assert rebuilt.flat() == scene.flat() and rebuilt.time.cfl == 0.2 and rebuilt.time.scheme == "symplectic1"
    assert _overrides_of(taichi_sph.load_scene("plate2d")) == []


def test_a_second_run_with_another_precision_restarts_taichi(tmp_path):
    """Taichi starts once per process: a run with another arch or fp resets it (ti.reset) and
    starts the new one; the earlier run's file stays readable and a third run goes back."""
    short = dict(COARSE, **{"time.end": 0.0004})
    f32 = taichi_sph.run("plate2d", out=tmp_path / "f32.h5", overrides=short)
    f64 = taichi_sph.run("plate2d", out=tmp_path / "f64.h5", overrides=short, fp=64)
    again = taichi_sph.run("plate2d", out=tmp_path / "again.h5", overrides=short)
    assert (f32.attrs["fp"], f64.attrs["fp"], again.attrs["fp"]) == (32, 64, 32)
    assert f64.frames[-1].pressure.dtype == np.float64 and f32.frames[-1].pressure.dtype == np.float32
    np.testing.assert_array_equal(f32.probes["P2"], again.probes["P2"])
    # the two precisions compute the same impact (the first steps, before contact, are all zeros)
    assert f64.probes["P2"].max() == pytest.approx(f32.probes["P2"].max(), rel=1e-3)
