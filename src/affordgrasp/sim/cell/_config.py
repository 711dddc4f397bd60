from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.sim._timestep import TIMESTEP

# The source box: a standard 800 x 600 mm Euro container (inner 0.56 x 0.76 x 0.22 m) in
# front of the robot, its long side across. ARMAR-6's hand and last wrist link reach ~30 cm
# behind the grasp centre, level with it in a top-down grasp: in the 600 x 400 container of the
# dev scenes (inner 0.40 x 0.56 m) only about one grasp in eight near the floor fits without
# touching a wall or the arm, in this one about half (``bench/bench_reach.py``).
DEFAULT_SOURCE_BOX = BoxSpec(center=(0.66, 0.0, 0.91), size=(0.56, 0.76, 0.22))
# The empty target box to the robot's right, on its own table, within reach of the right arm.
DEFAULT_TARGET_BOX = BoxSpec(center=(0.45, -0.72, 0.87), size=(0.36, 0.40, 0.16))


@dataclass(frozen=True, kw_only=True)
class SettleConfig:
    """When the pile counts as settled while objects are dropped one by one.

    Attributes:
        lin_tol: Every released object moves slower than this, m/s ...
        ang_tol: ... and turns slower than this, rad/s ...
        still_checks: ... at this many checks in a row.
        check_every: Physics steps between checks (fixed, so settling is reproducible).
        min_time: Simulated time after a release before the first check counts, s.
        max_time_per_drop: Time limit after one release, s.
        max_time_final: Time limit of the last settle after all drops, s.
        max_redrops: An object that ends outside the box is picked up and dropped again this
            often; after that it stays where it is and is reported with ``in_box`` false.
        clearance: Height, m, of a released object's lowest point over the pile (or floor) below it.
    """

    lin_tol: float = 0.01
    ang_tol: float = 0.1
    still_checks: int = 2
    check_every: int = 25
    min_time: float = 0.1
    max_time_per_drop: float = 2.0
    max_time_final: float = 3.0
    max_redrops: int = 2
    clearance: float = 0.05

    def __post_init__(self) -> None:
        positive = (self.lin_tol, self.ang_tol, self.max_time_per_drop, self.max_time_final)
        if min(positive) <= 0 or self.min_time < 0 or self.clearance < 0:
            raise InputError(f"settle tolerances and times must be positive, got {self!r}")
        if self.still_checks < 1 or self.check_every < 1 or self.max_redrops < 0:
            raise InputError(f"still_checks, check_every >= 1 and max_redrops >= 0, got {self!r}")


@dataclass(frozen=True, kw_only=True)
class CellConfig:
    """Layout and physics of the work cell. The MuJoCo world frame is the robot frame where
    the robot starts (its odometry frame).

    Attributes:
        robot: Attach ARMAR-6 (``affordgrasp.sim.robot``) and use its head camera; False gives
            an object-only cell with a stand-in head camera (fast, for tests).
        mobile_base: The robot's platform drives on actuated planar joints (x, y, yaw) and
            collides with the tables and boxes; False keeps it fixed at the origin, as the
            paper's robot stands (and as every episode so far ran: the extra joints change
            the physics a little, enough for a pile to go another way).
        source_box: Inner volume of the cluttered box, robot frame.
        target_box: Inner volume of the empty box objects are placed into.
        wall: Thickness of box walls and floors, m.
        table_overhang: Table top beyond a box's outer walls on every side, m.
        head_camera_pos: Stand-in camera position, m, robot frame (robot=False only); default
            where ARMAR-6's head camera is in its home pose.
        head_camera_pitch_deg: Stand-in camera's downward pitch, ° (0 looks along +x).
        head_camera_fovy_deg: Stand-in camera's vertical field of view, °; 58° gives the team's
            intrinsics at 640 x 480 (fx = fy = 432.97 px), as the robot's head camera has.
        timestep: Physics step, s; by default the one the robot and the objects' contacts are
            tuned for (1/300 s, three to a 10 ms control tick).
        cone: Friction cone; elliptic as the robot's hands were tuned with.
        impratio: Frictional-to-normal impedance ratio, as the robot's hands were tuned with.
        margin: Contact margin of the static cell geoms (tables, boxes, floor), m.
        settle: When dropping and settling stop.
        sleep: Once the pile has settled, let resting bodies sleep (MuJoCo's island sleeping,
            as Bullet and PhysX do by default): an island at rest costs no contact or solver
            work until an awake body touches it, which wakes the whole island. Grasps are
            computed in full, and so is everything that moves. False keeps every body awake.
        obstacles: Solid static boxes in the cell that the robot is not told about (a pillar,
            a fence, a cable tray: ``BoxSpec.size`` is the whole box), robot frame. They are
            not in the known boxes, so the robot only feels them.
    """

    robot: bool = False
    mobile_base: bool = False
    source_box: BoxSpec = DEFAULT_SOURCE_BOX
    target_box: BoxSpec = DEFAULT_TARGET_BOX
    wall: float = 0.01
    table_overhang: float = 0.05
    head_camera_pos: tuple[float, float, float] = (0.205, 0.0, 1.73)
    head_camera_pitch_deg: float = 60.0
    head_camera_fovy_deg: float = 58.0
    timestep: float = TIMESTEP
    cone: Literal["pyramidal", "elliptic"] = "elliptic"
    impratio: float = 10.0
    margin: float = 0.0005
    settle: SettleConfig = field(default_factory=SettleConfig)
    sleep: bool = True
    obstacles: tuple[BoxSpec, ...] = ()

    def __post_init__(self) -> None:
        if self.mobile_base and not self.robot:
            raise InputError(
                "mobile_base needs the robot: CellConfig(robot=True, mobile_base=True)"
            )
        if not isinstance(self.source_box, BoxSpec) or not isinstance(self.target_box, BoxSpec):
            raise InputError("source_box and target_box must be BoxSpec instances")
        if not 0.002 <= self.wall <= 0.05:
            raise InputError(f"wall thickness must be 2-50 mm, got {self.wall} m")
        if not 1e-4 <= self.timestep <= 0.01:
            raise InputError(f"timestep must be 0.1-10 ms, got {self.timestep} s")
        if self.cone not in ("pyramidal", "elliptic"):
            raise InputError(f"cone must be 'pyramidal' or 'elliptic', got {self.cone!r}")
        if not (np.isfinite(self.impratio) and self.impratio >= 1):
            raise InputError(f"impratio must be >= 1, got {self.impratio}")
        if not 0 <= self.margin <= 0.01:
            raise InputError(f"margin must be 0-10 mm, got {self.margin} m")
        if not 10 <= self.head_camera_fovy_deg <= 120:
            raise InputError(f"camera fovy must be 10-120°, got {self.head_camera_fovy_deg}")
        pos = tuple(float(v) for v in self.head_camera_pos)
        if len(pos) != 3 or not np.all(np.isfinite(pos)):
            raise InputError(f"head_camera_pos needs 3 finite values, got {self.head_camera_pos}")
        object.__setattr__(self, "head_camera_pos", pos)
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if not all(isinstance(b, BoxSpec) for b in self.obstacles):
            raise InputError("obstacles must be BoxSpec instances (centre, whole size, yaw)")
        for box in (self.source_box, self.target_box):
            if box.floor_z - self.wall < 0.05:
                raise InputError(f"box floor at {box.floor_z:.3f} m leaves no room for a table")
