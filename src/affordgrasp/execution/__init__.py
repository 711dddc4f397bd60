"""Step VI: executing a selected grasp and placing the object, always abortable.

``ArmKinematics`` is the robot's model of itself (FK, mink IK, collisions with its body and the
known boxes); ``label_affordances`` marks which arm can take each grasp; ``GraspExecutor`` runs
pre-pose, guarded approach, close, lift, VMP transport, release and return on any ``Robot``.
"""

from typing import TYPE_CHECKING

from affordgrasp.execution._vmp import VMP, VMPConfig

if TYPE_CHECKING:
    from affordgrasp.execution._config import ExecutorConfig, Phase
    from affordgrasp.execution._executor import GraspExecutor
    from affordgrasp.execution._feasibility import (
        GraspPlan,
        label_affordances,
        plan_grasp,
        prepose_of,
    )
    from affordgrasp.execution._held import held_extent, held_points, wall_crossing
    from affordgrasp.execution._kinematics import ArmKinematics, Contact, IKResult, KinematicsConfig
    from affordgrasp.execution._motion import placing_demonstration
    from affordgrasp.execution._placing import can_place, find_place_poses
    from affordgrasp.execution._pull_plan import PullPlan, plan_pull
    from affordgrasp.execution._report import (
        FAILURE_CODES,
        ExecutionError,
        ExecutionEvent,
        ExecutionReport,
    )
    from affordgrasp.execution._seen import SeenObstacles
    from affordgrasp.execution._variants import DEFAULT_TILTS_DEG, grasp_variants

__all__ = [
    "DEFAULT_TILTS_DEG",
    "FAILURE_CODES",
    "VMP",
    "ArmKinematics",
    "Contact",
    "ExecutionError",
    "ExecutionEvent",
    "ExecutionReport",
    "ExecutorConfig",
    "GraspExecutor",
    "GraspPlan",
    "IKResult",
    "KinematicsConfig",
    "Phase",
    "PullPlan",
    "SeenObstacles",
    "VMPConfig",
    "can_place",
    "find_place_poses",
    "grasp_variants",
    "held_extent",
    "held_points",
    "label_affordances",
    "placing_demonstration",
    "plan_grasp",
    "plan_pull",
    "prepose_of",
    "wall_crossing",
]

_LAZY = {
    # The kinematics need the sim extra (MuJoCo, mink, the ARMAR-6 model): imported on first use
    # so that the VMP (pure numpy) works without it.
    "ArmKinematics": "_kinematics",
    "Contact": "_kinematics",
    "IKResult": "_kinematics",
    "KinematicsConfig": "_kinematics",
    "DEFAULT_TILTS_DEG": "_variants",
    "GraspPlan": "_feasibility",
    "PullPlan": "_pull_plan",
    "SeenObstacles": "_seen",
    "can_place": "_placing",
    "find_place_poses": "_placing",
    "grasp_variants": "_variants",
    "label_affordances": "_feasibility",
    "plan_grasp": "_feasibility",
    "plan_pull": "_pull_plan",
    "prepose_of": "_feasibility",
    "FAILURE_CODES": "_report",
    "ExecutionError": "_report",
    "ExecutionEvent": "_report",
    "ExecutionReport": "_report",
    "ExecutorConfig": "_config",
    "Phase": "_config",
    "GraspExecutor": "_executor",
    "held_extent": "_held",
    "held_points": "_held",
    "wall_crossing": "_held",
    "placing_demonstration": "_motion",
}


def __getattr__(name: str) -> object:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'affordgrasp.execution' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"affordgrasp.execution.{module}"), name)
    globals()[name] = value
    return value
