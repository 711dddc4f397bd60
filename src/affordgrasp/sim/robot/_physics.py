"""The physics options the robot and hand models are tuned for."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from affordgrasp.errors import InputError
from affordgrasp.sim._timestep import TIMESTEP


@dataclass(frozen=True)
class PhysicsOptions:
    """Global MuJoCo options the robot's gains and the hand's contacts were tuned with.

    Attributes:
        timestep: s; 1/300 s makes the 10 ms control tick three steps. Contact solref time
            constants (the hand's 8 ms) need at least 2 steps per constant.
        integrator: ``implicitfast`` integrates the servos' damping implicitly (stable, cheap).
        cone: ``elliptic`` friction cones hold grasped objects without the pyramid's creep.
        impratio: Frictional-to-normal impedance ratio; > 1 reduces slip in grasps.
        iterations: Main solver iterations.
    """

    timestep: float = TIMESTEP
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 10.0
    iterations: int = 50

    def __post_init__(self) -> None:
        if not 0 < self.timestep <= 0.004:
            raise InputError(f"timestep must be in (0, 0.004] s for the hand, got {self.timestep}")
        if self.integrator not in _INTEGRATORS:
            raise InputError(f"integrator must be one of {sorted(_INTEGRATORS)}")
        if self.cone not in _CONES:
            raise InputError(f"cone must be one of {sorted(_CONES)}")
        if self.impratio < 1 or self.iterations < 1:
            raise InputError("impratio must be >= 1 and iterations >= 1")


_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


DEFAULT_PHYSICS = PhysicsOptions()


def apply_physics_options(spec: mujoco.MjSpec, options: PhysicsOptions = DEFAULT_PHYSICS) -> None:
    """Set ``spec``'s global options (timestep, integrator, cone, impratio, iterations).

    A world that attaches the robot keeps its own options; call this on the world's spec.
    """
    o = options
    spec.option.timestep = o.timestep
    spec.option.integrator = _INTEGRATORS[o.integrator]
    spec.option.cone = _CONES[o.cone]
    spec.option.impratio = o.impratio
    spec.option.iterations = o.iterations
