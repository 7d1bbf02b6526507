"""HDF5 output of a run (h5py), an XDMF index for ParaView, and the reader.

One file per run:

    /                 attrs: package version, backend, precision, status, derived quantities
    /scene            attrs: every scene value as "section.key"; dataset `text`: the scene file
    /probes/time      (n,) float64, s: one row per step
    /probes/<name>    (n,) float64, Pa gauge
    /frames/<000042>  position (N, d), velocity (N, d), density (N,), pressure (N,), active (N,)
                      attrs: time, step
    /checkpoint       the latest full state (position, velocity, density, tag) for --resume

Everything is appended and flushed as it comes, so a run that is killed leaves a readable
file with all it had written. The XDMF file beside it is rewritten after each frame.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from taichi_sph.errors import OutputError
from taichi_sph.platform import awake
from taichi_sph.version import __version__


def check_writable(path: Path, force: bool) -> None:
    """Refuse, before any work, an output that exists (without force) or cannot be created."""
    if path.exists() and not force:
        raise OutputError(f"--out {path}: the file exists; pass --force to overwrite it, "
                          f"or --resume {path} to continue it")
    if path.exists() and path.is_dir():
        raise OutputError(f"--out {path}: is a directory; expected a file name ending in .h5")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        try:
            parent.mkdir(parents=True)
        except OSError as exc:
            raise OutputError(f"--out {path}: cannot create the directory {parent} ({exc.strerror})") from None
    if not parent.is_dir():
        raise OutputError(f"--out {path}: {parent} is not a directory")
    import os
    if not os.access(parent, os.W_OK):
        raise OutputError(f"--out {path}: the directory {parent} is not writable")


def _attr(value):
    if isinstance(value, (tuple, list)):
        if value and all(isinstance(v, str) for v in value):  # names (resolution.symmetry's axes): "x,y"
            return ",".join(value)
        return np.asarray(value, dtype=float)
    return value


class Recorder:
    """Writes one run. Use as a context manager or call close(status)."""

    def __init__(self, path: str | Path, scene, sim, *, force: bool = False, resume: bool = False):
        self.path = Path(path)
        self.scene = scene
        self.sim = sim
        if not resume:
            check_writable(self.path, force)
        try:
            self.file = h5py.File(self.path, "a" if resume else "w")
        except OSError as exc:
            raise OutputError(f"--out {self.path}: cannot be opened for writing ({exc}); "
                              "is another run writing it?") from None
        if resume:
            self.frame_count = len(self.file["frames"])
            self._truncate_probes(sim.time)
        else:
            self.frame_count = 0
            self._write_header()
        self.file.attrs["status"] = "running"
        self.file.flush()

    # -- header -----------------------------------------------------------------------------
    def _write_header(self) -> None:
        f, s, sim = self.file, self.scene, self.sim
        f.attrs["package"] = "taichi-sph"
        f.attrs["version"] = __version__
        f.attrs["arch"] = sim.backend.arch
        f.attrs["arch_started"] = sim.backend.started
        f.attrs["fp"] = sim.backend.fp
        f.attrs["cpus_kept_awake"] = awake.running()  # the wall time depends on it (awake.py)
        f.attrs["dim"] = s.dim
        for k, v in s.derived().items():
            f.attrs[k] = v
        f.attrs["ghost_capacity"] = sim.particles.ghost_capacity
        g = f.create_group("scene")
        g.create_dataset("text", data=s.text)
        g.attrs["source"] = s.source
        for k, v in s.flat().items():
            g.attrs[k] = _attr(v)
        if s.plate is not None:
            f.attrs["plate_bottom0"] = s.plate_bottom0
        f.attrs["water_surface"] = s.water_surface  # the still surface, the splash's zero (analysis/splash.py)
        p = f.create_group("probes")
        p.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
        positions = sim.probes.locations(s.plate_bottom0 if s.plate is not None else 0.0)
        for name, pos, probe in zip(sim.probes.names, positions, s.probes):
            d = p.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
            d.attrs["units"] = "Pa (gauge)"
            d.attrs["on_plate"] = probe.on_plate
            d.attrs["position"] = np.asarray(probe.position, dtype=float)
            d.attrs["initial_location"] = pos
        if s.output.plate_map:
            m = f.create_group("plate_map")
            m.attrs["every"] = s.output.plate_map_every
            m.attrs["units"] = "Pa (gauge)"
            for axis, offsets in zip("xy", s.plate_map_offsets()):
                m.attrs[f"offsets_{axis}"] = offsets  # from the plate centre (m)
            m.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
            m.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
            shape = tuple(s.output.plate_map)
            m.create_dataset("pressure", shape=(0, *shape), maxshape=(None, *shape), dtype="f4",
                             chunks=(max(1, 65536 // math.prod(shape)), *shape))
        f.create_group("frames")

    def _truncate_probes(self, time: float) -> None:
        """On resume, drop probe rows written after the checkpoint (they will be recomputed)."""
        p = self.file["probes"]
        keep = int(np.searchsorted(p["time"][...], time, side="left"))
        for name in p:
            p[name].resize((keep,))
        if "plate_map" in self.file:
            m = self.file["plate_map"]
            keep = int(np.searchsorted(m["time"][...], time, side="left"))
            for name in m:
                m[name].resize((keep, *m[name].shape[1:]))

    # -- data -------------------------------------------------------------------------------
    def append_probes(self, times: np.ndarray, values: np.ndarray) -> None:
        if len(times) == 0:
            return
        p = self.file["probes"]
        n0 = p["time"].shape[0]
        n1 = n0 + len(times)
        p["time"].resize((n1,))
        p["time"][n0:n1] = times
        for k, name in enumerate(self.sim.probes.names):
            p[name].resize((n1,))
            p[name][n0:n1] = values[:, k]
        self.file.flush()

    def append_plate_maps(self, times: np.ndarray, steps: np.ndarray, maps: np.ndarray) -> None:
        if len(times) == 0:
            return
        m = self.file["plate_map"]
        n0 = m["time"].shape[0]
        n1 = n0 + len(times)
        for name, data in (("time", times), ("step", steps), ("pressure", maps)):
            m[name].resize((n1, *m[name].shape[1:]))
            m[name][n0:n1] = data
        self.file.flush()

    def write_frame(self) -> None:
        frame = self.sim.frame()
        g = self.file["frames"].create_group(f"{self.frame_count:06d}")
        for k, v in frame.items():
            g.create_dataset(k, data=v)
        g.attrs["time"] = self.sim.time
        g.attrs["step"] = self.sim.step_count
        g.attrs["retired"] = self.sim.counts()["retired"]  # splash that has left the domain so far
        if self.scene.plate is not None:
            g.attrs["plate_bottom"] = self.scene.plate_bottom(self.sim.time)
        self.frame_count += 1
        self.write_checkpoint()
        self.file.flush()
        write_xdmf(self.path, self.file)

    def write_checkpoint(self) -> None:
        """The state needed to resume: slot-order fluid arrays, time and step."""
        if "checkpoint" in self.file:
            del self.file["checkpoint"]
        g = self.file.create_group("checkpoint")
        for k, v in self.sim.state().items():
            g.create_dataset(k, data=v)
        g.attrs["time"] = self.sim.time
        g.attrs["step"] = self.sim.step_count
        self.file.flush()

    def close(self, status: str, **info) -> None:
        if not self.file.id.valid:
            return
        self.file.attrs["status"] = status
        for k, v in info.items():
            self.file.attrs[k] = v
        self.file.flush()
        self.file.close()


def write_xdmf(h5_path: Path, f: h5py.File) -> None:
    """A temporal collection of the particle frames, as ParaView's XDMF reader wants it."""
    frames = f["frames"]
    dim = int(f.attrs["dim"])
    name = h5_path.name
    grids = []
    for key in sorted(frames):
        g = frames[key]
        n = g["position"].shape[0]
        geometry = "XY" if dim == 2 else "XYZ"
        prec = g["position"].dtype.itemsize
        attrs = []
        for field_name, kind in (("velocity", "Vector"), ("density", "Scalar"), ("pressure", "Scalar"),
                                 ("active", "Scalar"), ("level", "Scalar")):
            if field_name not in g:  # (level: resolution.levels only)
                continue
            ds = g[field_name]
            dims = f"{n} {dim}" if kind == "Vector" else f"{n}"
            number = "UChar" if ds.dtype == np.uint8 else "Float"
            attrs.append(
                f'        <Attribute Name="{field_name}" AttributeType="{kind}" Center="Node">\n'
                f'          <DataItem Dimensions="{dims}" NumberType="{number}" Precision="{ds.dtype.itemsize}" '
                f'Format="HDF">{name}:/frames/{key}/{field_name}</DataItem>\n'
                f'        </Attribute>')
        grids.append(
            f'      <Grid Name="frame{key}" GridType="Uniform">\n'
            f'        <Time Value="{g.attrs["time"]:.9g}"/>\n'
            f'        <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>\n'
            f'        <Geometry GeometryType="{geometry}">\n'
            f'          <DataItem Dimensions="{n} {dim}" NumberType="Float" Precision="{prec}" '
            f'Format="HDF">{name}:/frames/{key}/position</DataItem>\n'
            f'        </Geometry>\n' + "\n".join(attrs) + "\n      </Grid>")
    text = ('<?xml version="1.0" ?>\n<Xdmf Version="3.0">\n  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "\n".join(grids) + "\n    </Grid>\n  </Domain>\n</Xdmf>\n")
    tmp = h5_path.with_suffix(".xdmf.tmp")
    tmp.write_text(text)
    tmp.replace(h5_path.with_suffix(".xdmf"))


# -- reading -------------------------------------------------------------------------------

@dataclass
class RunFile:
    """What a run file holds, loaded into numpy (frames are read on demand)."""
    path: Path
    attrs: dict
    scene_values: dict
    scene_text: str
    time: np.ndarray
    probes: dict[str, np.ndarray]
    probe_attrs: dict[str, dict] = field(default_factory=dict)
    frame_keys: list[str] = field(default_factory=list)

    def frame(self, index: int) -> dict:
        with h5py.File(self.path, "r") as f:
            g = f["frames"][self.frame_keys[index]]
            out = {k: g[k][...] for k in g}
            out.update({k: g.attrs[k] for k in g.attrs})
            return out

    def plate_map(self):
        """The plate's bottom-face pressure maps, or None when the run recorded none."""
        from taichi_sph.analysis.plate_map import PlateMap
        with h5py.File(self.path, "r") as f:
            if "plate_map" not in f:
                return None
            m = f["plate_map"]
            offsets = [m.attrs[k][...] for k in ("offsets_x", "offsets_y") if k in m.attrs]
            return PlateMap(time=m["time"][...], step=m["step"][...], pressure=m["pressure"][...].astype(float),
                            offsets=offsets)

    def frame_times(self) -> np.ndarray:
        with h5py.File(self.path, "r") as f:
            return np.array([f["frames"][k].attrs["time"] for k in self.frame_keys])


def read_run(path: str | Path) -> RunFile:
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except (OSError, FileNotFoundError) as exc:
        raise OutputError(f"{path}: cannot be opened as an HDF5 run file ({exc})") from None
    with f:
        if "probes" not in f or "scene" not in f:
            raise OutputError(f"{path}: not a taichi-sph run file (no /probes or /scene)")
        attrs = {k: _plain(v) for k, v in f.attrs.items()}
        scene_values = {k: _plain(v) for k, v in f["scene"].attrs.items()}
        text = f["scene"]["text"][()]
        text = text.decode() if isinstance(text, bytes) else str(text)
        probes = {k: f["probes"][k][...] for k in f["probes"] if k != "time"}
        probe_attrs = {k: {a: _plain(v) for a, v in f["probes"][k].attrs.items()} for k in probes}
        return RunFile(path=path, attrs=attrs, scene_values=scene_values, scene_text=text,
                       time=f["probes"]["time"][...], probes=probes, probe_attrs=probe_attrs,
                       frame_keys=sorted(f["frames"]) if "frames" in f else [])


def differing_scene_values(recorded: dict, scene) -> list[str]:
    """The keys ("section.key") whose value in a run file's scene values (RunFile.scene_values)
    is not `scene`'s resolved value: what a preset or a default set, not only the text. Keys the
    file lacks were added since it was written and are not compared (a new key's default keeps
    the old behaviour); where it was loaded from ("source") is not a value."""
    values = {k: _plain(_attr(v)) for k, v in scene.flat().items()}
    return [k for k, v in recorded.items() if k != "source" and values.get(k) != v]


def same_scene_values(recorded: dict, scene) -> bool:
    """Do a run file's scene values agree with `scene`'s resolved values (differing_scene_values)?"""
    return not differing_scene_values(recorded, scene)


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, bytes):
        return v.decode()
    return v


def to_json(obj) -> str:
    return json.dumps(obj, indent=2, default=_plain)
