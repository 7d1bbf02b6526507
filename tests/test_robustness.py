"""Failing loudly and losing nothing: blow-ups, kills, interrupts and resumes."""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import ROOT, SCENES

from taichi_sph.config import scene
from taichi_sph.io.runner import INTERRUPT_ENV
from taichi_sph.sph.solver import INSIDE_PLATE, BlowUp, Simulation

COARSE = ["--set", "resolution.dx=0.04"]


def start(*args):
    return subprocess.Popen([sys.executable, "-m", "taichi_sph", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_for(path, predicate, timeout=300):
    """Poll a file being written by another process until predicate(h5file) holds."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists():
            try:
                with h5py.File(path, "r", locking=False) as f:
                    if predicate(f):
                        return
            except (OSError, KeyError):
                pass
        time.sleep(0.2)
    raise AssertionError(f"{path}: condition not reached in {timeout} s")


def probe_series(path):
    with h5py.File(path, "r") as f:
        return {k: f["probes"][k][...] for k in f["probes"]}


def test_unstable_scene_stops_with_when_and_where(tmp_path):
    # Mach 0.8: the plate at 4 m/s into water whose sound speed is 5 m/s cannot stay weakly compressible
    out = tmp_path / "unstable.h5"
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", str(SCENES / "plate2d.toml"), *COARSE,
                           "--set", "fluid.c0=5", "--set", "time.end=0.05", "--out", str(out), "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 3, proc.stderr
    assert "blow-up at step" in proc.stderr and "particle" in proc.stderr and "Traceback" not in proc.stderr
    with h5py.File(out, "r") as f:
        status = f.attrs["status"]
        assert status.startswith("failed: blow-up at step")
        n = f["probes/time"].shape[0]
        assert n == f.attrs["failure_step"] + 1 and n > 1  # every step up to the failing one
        assert np.all(np.isfinite(f["probes/P2"][...]))


def test_particle_inside_the_plate_is_reported(cpu):
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", "plate.thickness=0.15"])
    sim = Simulation(s)
    state = sim.state()
    k = 5
    centre = (s.plate_centre[0], s.plate_bottom0 + 0.075)
    state["position"][k] = centre
    sim.set_state(state["position"], state["velocity"], state["density"], state["tag"], time=0.0, step=0)
    with pytest.raises(BlowUp) as err:
        sim.step()
    assert err.value.code == INSIDE_PLATE and err.value.particle == k
    assert "entered the plate" in str(err.value) and "particle 5" in str(err.value)


@pytest.mark.parametrize("start_below", [2e-5, -1e-6])
def test_particle_riding_under_the_plate_is_kept_out_of_it(cpu, start_below):
    """A particle just under the plate's face (start_below m; -1e-6: a hair inside it, as
    f32 rounding leaves a particle riding on the face) that falls slower than the plate ends
    the step under the plate's new face, reflected with the plate's velocity: it is neither
    left inside the moved plate nor reported as having entered it."""
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04"])
    sim = Simulation(s)
    state = sim.state()
    bottom, speed, _ = sim.plate_motion(0.0)
    k = int(np.argmin(np.abs(state["position"][:, 0] - s.plate_centre[0]) + np.abs(state["position"][:, -1] - bottom)))
    state["position"][k, -1] = bottom - start_below
    state["velocity"][k] = (0.0, -0.5 * speed)  # the plate falls at `speed`: it catches the particle up
    sim.set_state(state["position"], state["velocity"], state["density"], state["tag"], time=0.0, step=0)
    dt = sim.step().dt
    assert 0.5 * speed * dt > start_below  # the plate overtakes it within the step
    new_bottom, _, _ = sim.plate_motion(sim.time)
    z = sim.particles.position.to_numpy()[k, -1]
    u = sim.particles.velocity.to_numpy()[k, -1]
    assert z < new_bottom
    assert u < -speed  # reflected off a face moving down at `speed`: 2 (-speed) - u


def test_killed_run_leaves_a_readable_file(tmp_path):
    out = tmp_path / "killed.h5"
    proc = start("run", str(SCENES / "plate2d.toml"), *COARSE, "--set", "time.end=1.0",
                 "--set", "output.frame_every=0.0005", "--out", str(out), "--quiet")
    try:
        wait_for(out, lambda f: len(f["frames"]) >= 3)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    with h5py.File(out, "r") as f:
        frames = sorted(f["frames"])
        assert len(frames) >= 3
        for key in frames[:3]:
            g = f["frames"][key]
            assert g["position"].shape == (150 * 25, 2) and np.all(np.isfinite(g["pressure"][...]))
        assert f.attrs["status"] == "running"  # it never got to say otherwise
        assert f["probes/time"].shape == f["probes/P2"].shape


# the lagged symplectic scheme carries its rates between steps in the checkpoint (physics.md
# §9.6): named, on the accurate preset's other keys (whatever scheme the preset comes to choose);
# at C = 0.3, so that step 200 falls well inside the run (its own C = 0.4 ends it near step 205)
LAGGED = ["--set", "numerics.preset=accurate", "--set", "time.scheme=symplectic1", "--set", "time.cfl=0.3"]


@pytest.mark.parametrize("scheme", [[], LAGGED], ids=["seed", "symplectic1"])
def test_interrupted_run_resumes_bit_for_bit(tmp_path, scheme):
    """SIGINT at step 200 (of about 830; 270 with the lagged scheme at C = 0.3), then --resume:
    the series of an uninterrupted run, to the bit. $TAICHI_SPH_INTERRUPT_AT_STEP makes the run
    send itself the SIGINT after that step, through the handler a user's Ctrl-C reaches, so the
    interrupt lands at the same step on any machine, however fast (no race with a signal from
    outside)."""
    args = [str(SCENES / "plate2d.toml"), *COARSE, *scheme, "--set", "time.end=0.012", "--quiet"]
    quiet_env = {k: v for k, v in os.environ.items() if k != INTERRUPT_ENV}
    reference = tmp_path / "reference.h5"
    subprocess.run([sys.executable, "-m", "taichi_sph", "run", *args, "--out", str(reference)],
                   cwd=ROOT, check=True, capture_output=True, timeout=600, env=quiet_env)

    out = tmp_path / "interrupted.h5"
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", *args, "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, env=dict(quiet_env, **{INTERRUPT_ENV: "200"}))
    assert proc.returncode == 130, proc.stderr
    assert "SIGINT" in proc.stderr and "(step 200)" in proc.stderr and f"--resume {out}" in proc.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "interrupted"
        assert f["checkpoint"].attrs["step"] == 200
        assert len(f["probes/time"]) == 200

    resumed = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "--resume", str(out), "--quiet"],
                             cwd=ROOT, capture_output=True, text=True, timeout=600, env=quiet_env)
    assert resumed.returncode == 0, resumed.stderr
    want, got = probe_series(reference), probe_series(out)
    assert got["time"].shape == want["time"].shape
    for name in want:  # cpu sums in a fixed order: the resumed series is the same to the bit
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "complete"


@pytest.mark.quick
def test_bad_interrupt_step_is_refused(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", str(SCENES / "hydrostatic2d.toml"),
                           "--set", "time.end=0.002", "--out", str(tmp_path / "x.h5"), "--quiet"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, **{INTERRUPT_ENV: "soon"}))
    assert proc.returncode == 2 and INTERRUPT_ENV in proc.stderr and "'soon'" in proc.stderr, proc.stderr


def test_resume_of_a_complete_run_is_refused(tmp_path):
    out = tmp_path / "done.h5"
    subprocess.run([sys.executable, "-m", "taichi_sph", "run", str(SCENES / "hydrostatic2d.toml"),
                    "--set", "time.end=0.002", "--out", str(out), "--quiet"], cwd=ROOT, check=True,
                   capture_output=True, timeout=600)
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "--resume", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "already complete" in proc.stderr


def plate_p2(fp, extra=()):
    from conftest import use_backend
    from test_physics import run_probes
    use_backend("cpu", fp)
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", "time.end=0.002", *extra])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    return sim, t, p


def test_f32_and_f64_agree_on_the_p2_peak():
    _, _, p32 = plate_p2(32)
    _, _, p64 = plate_p2(64)
    assert p32[:, 1].max() == pytest.approx(p64[:, 1].max(), rel=0.02)


def test_tank_stays_still_while_the_plate_falls_towards_it():
    # The seed starts the plate above the water. Mirror ghosts make the water feel a face from
    # 2h away (0.104 m at dx = 0.04), so start 0.2 m up: until the plate is within 2h, at
    # (0.2 - 0.104) / 4 = 24 ms, the tank must stay still.
    sim, t, p = plate_p2(32, ["plate.gap=0.2", "tank.height=1.5", "time.end=0.02"])
    assert np.all(p == 0.0)  # no water at the probes: gauge 0 before contact
    speed = np.linalg.norm(sim.frame()["velocity"], axis=1)
    assert speed.max() < 0.01  # m/s
