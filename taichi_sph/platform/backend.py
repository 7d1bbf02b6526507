"""Backend selection: ti.init for cpu / cuda / vulkan / metal / gpu, never a silent fallback.

Taichi falls back to the CPU when a requested GPU backend is missing; a user who asked for
cuda and got x64 would publish CPU timings as GPU ones. `init` checks the arch Taichi really
started on and raises BackendError if it differs from the request.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from taichi_sph.errors import BackendError, UsageError

ARCHES = ("cpu", "cuda", "vulkan", "metal", "gpu")
PRECISIONS = (32, 64)


def add_options(parser, fp: bool = True) -> None:
    """--arch (and --fp), as every command that starts a backend takes them; check_arch and
    parse_fp check what was given."""
    parser.add_argument("--arch", default="cpu", help="cpu | cuda | vulkan | metal | gpu (default cpu)")
    if fp:
        parser.add_argument("--fp", default="32", help="float precision: 32 or 64 (default 32)")


def check_arch(arch: str) -> str:
    """The --arch option as given, or UsageError (exit 2) naming the backends: every command
    checks it with this before it reads a scene or starts anything."""
    if arch not in ARCHES:
        raise UsageError(f"--arch {arch}: unknown backend; expected one of {', '.join(ARCHES)}")
    return arch


def parse_fp(text: str | int) -> int:
    """The --fp option as bits (32 or 64), or UsageError (exit 2)."""
    if str(text) not in ("32", "64"):
        raise UsageError(f"--fp {text}: expected 32 or 64")
    return int(text)


@dataclass(frozen=True)
class Backend:
    arch: str  # what the user asked for
    started: str  # what Taichi started on (x64, arm64, cuda, vulkan, metal)
    fp: int

    @property
    def is_gpu(self) -> bool:
        return self.started not in ("x64", "arm64")


_current: Backend | None = None

# Taichi's CFG optimisation (store-to-load forwarding and dead-store elimination on its own IR,
# before LLVM or SPIR-V) is a reaching-definition analysis over each offloaded task; on the
# fused step and list-building kernels it was 70 % of the compile time (ti.profiler's scoped
# table: 7.5 of 10.4 s for plate2d). Without it the kernels compile in 2.9 s and give the same
# bits (every probe, frame and checkpoint array of that run compared; tests/test_kernel_cache.py
# holds it), the backends' own compilers doing the same forwarding. $TI_CFG_OPTIMIZATION=1
# turns it back on (docs/performance.md, "Compilation").
CFG_OPTIMIZATION_ENV = "TI_CFG_OPTIMIZATION"


def compile_options() -> dict:
    """ti.init's compile options: Taichi's CFG optimisation off unless $TI_CFG_OPTIMIZATION says."""
    return {} if os.environ.get(CFG_OPTIMIZATION_ENV, "") else {"cfg_optimization": False}


def init(arch: str = "cpu", fp: int = 32, *, debug: bool = False, kernel_profiler: bool = False) -> Backend:
    """Start Taichi on `arch` with `fp`-bit floats (and Taichi's kernel profiler, for
    `bench --profile`); return what was started.

    Calling it again with the same request is a no-op; a different request resets Taichi
    (all fields are lost), which is what tests parametrised over backends need.
    """
    global _current
    if arch not in ARCHES:
        raise BackendError(f"unknown backend --arch {arch!r}: expected one of {', '.join(ARCHES)}")
    if fp not in PRECISIONS:
        raise BackendError(f"unknown precision --fp {fp!r}: expected 32 or 64")
    if _current is not None and (_current.arch, _current.fp) == (arch, fp):
        return _current

    os.environ.setdefault("TI_LOG_LEVEL", "warn")
    import taichi as ti

    if _current is not None:
        ti.reset()
    requested = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan, "metal": ti.metal, "gpu": ti.gpu}[arch]
    real = ti.f32 if fp == 32 else ti.f64
    try:
        ti.init(arch=requested, default_fp=real, default_ip=ti.i32, debug=debug,
                offline_cache=True, kernel_profiler=kernel_profiler, **compile_options())
    except Exception as exc:  # taichi raises RuntimeError with driver details
        raise BackendError(f"backend {arch!r} failed to start: {exc}") from exc
    started = ti.lang.impl.current_cfg().arch.name
    cpu_arches = ("x64", "arm64")
    if (arch == "cpu") != (started in cpu_arches) or (arch not in ("cpu", "gpu") and started != arch):
        ti.reset()
        _current = None
        hint = {
            "cuda": "an NVIDIA GPU with its driver",
            "vulkan": "a Vulkan driver (a GPU driver, or Mesa's software driver: apt-get install mesa-vulkan-drivers)",
            "metal": "macOS on Apple silicon",
            "gpu": "a CUDA, Vulkan or Metal capable GPU and driver",
        }.get(arch, "")
        raise BackendError(f"backend {arch!r} is not available here (Taichi started {started!r}); it needs {hint}")
    if fp == 64 and started == "metal":
        ti.reset()
        _current = None
        raise BackendError("backend 'metal' has no 64-bit floats: use --fp 32")
    _current = Backend(arch=arch, started=started, fp=fp)
    return _current


def current() -> Backend:
    if _current is None:
        raise BackendError("taichi_sph.platform.backend.init() has not been called")
    return _current


def available(arch: str) -> bool:
    """True when `arch` starts here (used by tests to skip absent backends with a reason)."""
    global _current
    previous = _current
    try:
        init(arch)
        return True
    except BackendError:
        return False
    finally:
        if previous is not None and _current != previous:
            init(previous.arch, previous.fp)
