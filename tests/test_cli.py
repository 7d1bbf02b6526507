"""The command line end to end, as a user runs it: run -> HDF5 (+ XDMF) -> report."""

import json
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import ROOT, SCENES

COARSE = ["--set", "resolution.dx=0.04", "--set", "time.end=0.0015", "--set", "output.frame_every=0.0005"]


def taichi_sph(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def plate_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "plate.h5"
    proc = taichi_sph("run", str(SCENES / "plate2d.toml"), *COARSE, "--out", str(out), "--quiet")
    return out, proc


def test_run_writes_a_complete_file(plate_run):
    out, proc = plate_run
    assert "particle-steps/s" in proc.stdout and "peak P2" in proc.stdout
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "complete"
        assert f.attrs["version"] and f.attrs["arch"] == "cpu" and f.attrs["fp"] == 32
        from taichi_sph.platform import awake
        assert f.attrs["cpus_kept_awake"] in ((0, awake.cpu_count()) if awake.wanted("auto", True) else (0,))
        assert f.attrs["h"] == pytest.approx(0.052) and f.attrs["particle_mass"] == pytest.approx(1.6)
        assert f["scene"].attrs["resolution.dx"] == pytest.approx(0.04)
        assert "[plate]" in f["scene/text"][()].decode()
        t = f["probes/time"][...]
        assert np.all(np.diff(t) > 0) and t[-1] >= 0.0015 - 1e-4
        for name in ("P1", "P2", "P3"):
            assert f[f"probes/{name}"].shape == t.shape
        frames = sorted(f["frames"])
        assert len(frames) >= 4  # t = 0, every 0.5 ms, and the end
        g = f["frames"][frames[-1]]
        n = 150 * 25
        assert g["position"].shape == (n, 2) and g["pressure"].shape == (n,)
        assert np.all(np.isfinite(g["pressure"][...]))
    xdmf = out.with_suffix(".xdmf").read_text()
    assert xdmf.count("<Grid Name=\"frame") == len(frames) and "plate.h5:/frames/" in xdmf


def test_report_matches_the_probe_series(plate_run):
    out, _ = plate_run
    proc = taichi_sph("report", str(out), "--json")
    rows = {r["probe"]: r for r in json.loads(proc.stdout)["probes"]}
    with h5py.File(out, "r") as f:
        t = f["probes/time"][...]
        p2 = f["probes/P2"][...]
    assert rows["P2"]["peak_pa"] == pytest.approx(p2.max())
    assert rows["P2"]["peak_time"] == pytest.approx(t[np.argmax(p2)])
    assert 0 < rows["P2"]["impulse_seed_pa_s"] and 0 < rows["P2"]["impulse_integral_pa_s"]
    # the acoustic check at the centre probe, from the same series
    from taichi_sph.analysis import series

    acoustic = json.loads(proc.stdout)["acoustic"]
    check = series.acoustic_check(t, p2, 1000.0, 350.0, 4.0, 0.125)
    assert acoustic["probe"] == "P2"
    assert acoustic["ratio"] == pytest.approx(check.ratio) and acoustic["overshoot"] == pytest.approx(check.overshoot)
    assert 0.8 < acoustic["ratio"] < 1.2
    text = taichi_sph("report", str(out)).stdout
    assert "P2" in text and "peak (bar)" in text
    assert f"acoustic check at P2: mean {check.mean / 1e5:.3f} bar" in text
    assert f"overshoot {check.overshoot:.3f}" in text
    assert "velocity_table" not in acoustic and acoustic["velocity_ms"] == 4.0


def test_report_says_which_speed_a_tabulated_plate_is_checked_against(plate_run, tmp_path):
    out, _ = plate_run
    ramped = tmp_path / "ramped.h5"
    shutil.copy(out, ramped)
    with h5py.File(ramped, "r+") as f:  # as a run whose plate followed a ramp to 4 m/s
        f["scene"].attrs["plate.velocity_table"] = "ramp.csv"
    acoustic = json.loads(taichi_sph("report", str(ramped), "--json").stdout)["acoustic"]
    assert acoustic["velocity_table"] == "ramp.csv" and acoustic["velocity_ms"] == 4.0
    assert "V = 4 m/s is plate.velocity; the plate follows ramp.csv" in taichi_sph("report", str(ramped)).stdout


def test_plate_map_is_stored_and_drawn(plate_run, tmp_path):
    out, _ = plate_run
    with h5py.File(out, "r") as f:
        m = f["plate_map"]
        steps, pressure = m["step"][...], m["pressure"][...]
        assert pressure.shape == (len(steps), 25) and len(steps) >= 3
        assert np.all(steps % m.attrs["every"] == 0) and np.all(np.diff(steps) == m.attrs["every"])
        t, p2 = f["probes/time"][...], f["probes/P2"][...]
        offsets = m.attrs["offsets_x"]
        rows = np.searchsorted(t, m["time"][...])
    centre = int(np.argmin(np.abs(offsets)))  # P2 is the map's middle point
    np.testing.assert_allclose(pressure[:, centre], p2[rows], rtol=1e-6, atol=1.0)
    png = tmp_path / "map.png"
    proc = taichi_sph("report", str(out), "--plate-map", str(png))
    assert "plate map: " in proc.stdout and png.stat().st_size > 10_000
    peak = json.loads(taichi_sph("report", str(out), "--json").stdout)["plate_map"]
    assert peak["peak_pa"] == pytest.approx(pressure.max())


def test_plate_map_movie_has_every_map_and_the_peak_frame(plate_run, tmp_path):
    """`render --plate-map`: one frame per stored map, and a still at the peak whose pixel over
    the hottest map point shows the map's highest pressure (the default range is 0 .. that)."""
    import imageio.v2 as imageio

    from taichi_sph.render.colours import decode
    from taichi_sph.render.plate_map_view import MapLayout

    out, _ = plate_run
    movie = tmp_path / "map.mp4"
    proc = taichi_sph("render", str(out), "--plate-map", "--out", str(movie), "--size", "400x240", "--fps", "10")
    with h5py.File(out, "r") as f:
        pressure = f["plate_map/pressure"][...]
    assert f"{len(pressure)} plate maps" in proc.stdout
    assert imageio.get_reader(movie).count_frames() == len(pressure)
    k, point = np.unravel_index(np.argmax(pressure), pressure.shape)
    image = imageio.imread(tmp_path / "map_peak.png")[:, :, :3]
    lay = MapLayout.fit((400, 240), 8.0)
    t, distance = decode(image[lay.pixel_of_point(0, (point + 0.5) / pressure.shape[1], 0.5)])
    assert distance < 2 and t == pytest.approx(1.0, abs=1.5 / 255)


def test_plate_map_of_a_run_without_one_is_refused(tmp_path):
    out = tmp_path / "still.h5"
    taichi_sph("run", str(SCENES / "hydrostatic2d.toml"), "--set", "time.end=0.001", "--out", str(out), "--quiet")
    proc = taichi_sph("report", str(out), "--plate-map", str(tmp_path / "x.png"), check=False)
    assert proc.returncode == 2 and "holds no plate map" in proc.stderr and not (tmp_path / "x.png").exists()
    assert "acoustic" not in json.loads(taichi_sph("report", str(out), "--json").stdout)  # no plate, no check
    proc = taichi_sph("render", str(out), "--plate-map", "--out", str(tmp_path / "m.mp4"), check=False)
    assert proc.returncode == 2 and "holds no plate map" in proc.stderr and not (tmp_path / "m.mp4").exists()


def test_existing_output_is_not_overwritten(plate_run):
    out, _ = plate_run
    before = out.stat().st_mtime_ns
    proc = taichi_sph("run", str(SCENES / "plate2d.toml"), *COARSE, "--out", str(out), check=False)
    assert proc.returncode == 2 and "--force" in proc.stderr and "Traceback" not in proc.stderr
    assert out.stat().st_mtime_ns == before


@pytest.mark.quick
@pytest.mark.parametrize("args,needle", [
    (["run", "scenes/plate2d.toml", "--set", "resolution.dx=-1"], "resolution.dx"),
    (["run", "scenes/plate2d.toml", "--arch", "quantum"], "quantum"),
    (["run", "scenes/plate2d.toml", "--fp", "16"], "--fp"),
    (["run", "scenes/nope.toml"], "nope.toml"),
    (["run", "scenes/plate2d.toml", "--set", "plate.velocity"], "plate.velocity"),
    (["run", "scenes/plate2d.toml", "--out", "/proc/forbidden/x.h5"], "/proc/forbidden"),
    (["report", "scenes/plate2d.toml"], "plate2d.toml"),
])
def test_bad_command_lines_exit_2_without_traceback(args, needle, tmp_path):
    proc = taichi_sph(*args, check=False)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


ARCH_ERROR = "taichi-sph: error: --arch quantum: unknown backend; expected one of cpu, cuda, vulkan, metal, gpu"
FP_ERROR = "taichi-sph: error: --fp 16: expected 32 or 64"


@pytest.mark.quick
@pytest.mark.parametrize("command", [["run", "hydrostatic2d"], ["bench"], ["view", "hydrostatic2d"],
                                     ["render", "{out}.h5", "--out", "{out}.mp4"], ["sweep", "{out}"],
                                     ["study", "{out}"], ["hard-cases", "--out", "{out}"]])
def test_every_command_checks_arch_and_fp_alike(command, tmp_path, capsys):
    """One check of --arch and --fp (platform.backend.check_arch, parse_fp) for every command
    that takes them: the same one line, exit 2, before anything starts or is written."""
    from taichi_sph import cli

    args = [a.format(out=tmp_path / "out") for a in command]
    for option, value, message in (("--arch", "quantum", ARCH_ERROR), ("--fp", "16", FP_ERROR)):
        if command[0] in ("hard-cases", "render") and option == "--fp":
            continue  # no --fp: hard-cases runs its cases in both precisions, render reads a file
        with pytest.raises(SystemExit) as exit_status:
            cli.main([*args, option, value])
        assert exit_status.value.code == 2
        assert capsys.readouterr().err.strip() == message
    assert not list(tmp_path.iterdir())


def test_missing_gpu_backend_is_an_error_not_a_fallback():
    from conftest import arch_available
    if arch_available("cuda"):
        pytest.skip("cuda is present here")
    proc = taichi_sph("run", "scenes/hydrostatic2d.toml", "--arch", "cuda", "--out", "/tmp/never.h5",
                      "--force", check=False)
    assert proc.returncode == 2 and "cuda" in proc.stderr and "not available" in proc.stderr
