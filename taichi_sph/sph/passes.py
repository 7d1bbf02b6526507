"""The step as a sequence of passes (docs/physics.md §9.1).

A pass is one sweep of the step over the particles: a name, the benchmark's phase it is timed
in, and a ti.func

    run(plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status)

The fused step kernel runs a scene's passes in order (Simulation._step); the benchmark runs
each as its own kernel to time it. A scheme names its step as a sequence of roles
(STEP_PASSES, SYMPLECTIC_PASSES, LAGGED_PASSES); a role with the suffix "2" is the second
stage's, at the half step t + dt/2, and its pass is given the plate's bottom there.

Two kinds of role:
- the integrator's own (ghosts, probes, integrate, predict, predict1, correct and the second
  stage's ghosts2, probes2), one pass each, run by the Simulation (CORE_ROLES);
- the bodies' (gather, shepard, rates: BODY_ROLES). Each body of the scene (the water,
  sph/fluid.py; the air, sph/air.py) is asked in turn for the passes it runs in the role,
  given those of the bodies before it (`body.passes(role, before)`): the water's are the
  single-phase sweeps; a second phase adds its own after them, or takes the role over with a
  sweep of both phases and their interface. A body the scene does not have adds no pass, so
  its code is not in the step's kernel.
"""

from collections.abc import Callable
from dataclasses import dataclass

# The seed's Euler step and the Verlet leapfrog: one sweep at state n.
STEP_PASSES = ("ghosts", "gather", "shepard", "rates", "probes", "integrate")
# The symplectic scheme's two stages (Eq. 9.4): the passes at state n, then ghosts, gather and
# rates again at the half step n + 1/2 ("...2"), and the corrector.
SYMPLECTIC_PASSES = ("ghosts", "gather", "shepard", "rates", "probes", "predict",
                     "ghosts2", "gather2", "rates2", "correct")
# The lagged symplectic scheme (time.scheme = "symplectic1", Eq. 9.5): one sweep per step, at
# the half step. "predict1" chooses dt and predicts n + 1/2 with the rates of the previous
# step's sweep; the probes sample the half step ("probes2"). Its first step after a start or a
# load without those rates is preceded by PRIME_PASSES, a sweep at state n that supplies them.
LAGGED_PASSES = ("predict1", "ghosts2", "gather2", "rates2", "probes2", "correct")
PRIME_PASSES = ("ghosts", "gather", "rates")

CORE_ROLES = ("ghosts", "ghosts2", "probes", "probes2", "integrate", "predict", "predict1", "correct")
BODY_ROLES = ("gather", "shepard", "rates")
# the benchmark's phase of a role (bench.PHASES): the integrator's updates count as "integrate"
ROLE_PHASE = {"predict": "integrate", "predict1": "integrate", "correct": "integrate"}


@dataclass(frozen=True)
class Pass:
    name: str  # the role's name for the first body's pass ("rates", "gather2"), else the body's ("air.rates")
    phase: str  # the benchmark's phase it is timed in
    run: Callable  # ti.func(plate_bottom, plate_speed, plate_accel, probe_row, euler_step, status)
    half_step: bool  # a body's second-stage pass: run with the plate's bottom at t + dt/2


def role_base(role: str) -> str:
    """The role without its stage suffix: "rates2" -> "rates" ("predict1" is a role of its own)."""
    return role[:-1] if role.endswith("2") else role


def build(roles, core: dict[str, Callable], bodies) -> tuple[Pass, ...]:
    """The passes of a step whose roles are `roles`: a core role's from `core` (role -> run),
    a body role's from each body in turn."""
    passes = []
    for role in roles:
        base, half = role_base(role), role.endswith("2")
        stage = role[len(base):]
        phase = ROLE_PHASE.get(base, base)
        if base in BODY_ROLES:
            filled: tuple = ()
            for body in bodies:
                filled = body.passes(base, filled)
            passes += [Pass(name + stage, phase, run, half) for name, run in filled]
        else:
            passes.append(Pass(role, phase, core[role], False))  # (its own plate at the half step)
    return tuple(passes)
