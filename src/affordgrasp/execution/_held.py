"""What the hand holds: how far a grasped object reaches from the TCP, as the camera saw it
before the grasp and after the lift, and whether a joint path would sweep it into a known box's
wall.

The robot's collision model knows its hand, not what the hand holds: the executor carries an
object high enough over the rims by its reach (``HeldObject.hang``) and checks joint paths with
:func:`held_clash`. Points are in the robot frame, m, unless named otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import GraspAffordance
from affordgrasp.execution._kinematics import ArmKinematics
from affordgrasp.execution._seen import SeenObstacles
from affordgrasp.geometry import SE3, BoxSpec
from affordgrasp.perception import self_filter
from affordgrasp.robot import Arm, Robot

# Margin, m, by which a held object's reach must clear a known box's wall (``held_clash``).
HELD_MARGIN = 0.02

# At most this many of the held object's seen points are carried along a path check.
_HELD_SAMPLES = 200

# How far from the TCP a lifted object's points are looked for (``held_points``), m: beyond
# ``max_hang`` by a little, short of the robot's torso behind the box.
_HELD_RADIUS = 0.4


@dataclass(frozen=True, eq=False)
class HeldObject:
    """How far the object in the hand reaches from the TCP, as the executor knows it.

    Attributes:
        hang: How far it may reach below the TCP, m (capped at ``ExecutorConfig.max_hang``):
            while the hand is closed the safe heights, the transport's via-point and the
            release height grow by it.
        side: How far it may reach beside the TCP, m (same cap).
        seen: (below, beside) as the camera measured it after the lift, m; None when not
            measured.
        points_tcp: (M, 3) its points seen after the lift, TCP frame, m, at most
            ``_HELD_SAMPLES`` of them, carried rigidly with the TCP along path checks; None
            when not measured.
    """

    hang: float = 0.0
    side: float = 0.0
    seen: tuple[float, float] | None = None
    points_tcp: NDArray[np.float64] | None = None


def held_points(
    points_robot: NDArray[np.float64],
    tcp: NDArray[np.float64],
    *,
    rim_z: float,
    radius: float = _HELD_RADIUS,
    min_points: int = 20,
) -> NDArray[np.float64] | None:
    """The points of a lifted object in one frame, robot frame, m, or None when not all of it
    can be seen.

    The object's points are those within ``radius`` of the TCP and more than 1 cm above the
    rim of the box it was lifted from (the pile and the box stay below; the robot's own body
    is filtered out beforehand).

    Args:
        points_robot: (N, 3) points of one frame, robot frame, m, the robot's body removed.
        tcp: (3,) TCP position, robot frame, m.
        rim_z: Height of the rim of the box below the hand, m.
        radius: Largest distance from the TCP at which points count as the held object, m.
        min_points: Fewer points than this near the hand: nothing is measured.

    Returns:
        (M, 3) points; None when fewer than ``min_points`` are seen or the object reaches down
        to the rim, where the rest of it is hidden.
    """
    pts = np.asarray(points_robot, dtype=np.float64).reshape(-1, 3)
    tcp = np.asarray(tcp, dtype=np.float64)
    cut = rim_z + 0.01
    near = pts[(pts[:, 2] > cut) & (np.linalg.norm(pts - tcp, axis=1) < radius)]
    if len(near) < min_points or float(near[:, 2].min()) < cut + 0.015:
        return None
    return near


def held_extent(held: NDArray[np.float64], tcp: NDArray[np.float64]) -> tuple[float, float]:
    """How far a lifted object reaches below and beside the hand.

    Args:
        held: (M, 3) the object's points (:func:`held_points`), robot frame, m.
        tcp: (3,) TCP position, robot frame, m.

    Returns:
        (below, beside): the lowest point's depth under the TCP and the largest horizontal
        distance of a point from it, m.
    """
    pts = np.asarray(held, dtype=np.float64).reshape(-1, 3)
    tcp = np.asarray(tcp, dtype=np.float64)
    beside = float(np.max(np.linalg.norm(pts[:, :2] - tcp[:2], axis=1)))
    return max(0.0, float(tcp[2] - pts[:, 2].min())), beside


def wall_crossing(
    box: BoxSpec, points_robot: NDArray[np.float64], *, wall: float, margin: float
) -> NDArray[np.bool_]:
    """(N,) points that would be in or within ``margin`` of one of ``box``'s side walls
    (``wall`` thick, outside its inner volume) below its rim plus ``margin``."""
    local = box.to_box_frame(points_robot)
    half = np.asarray(box.size) / 2
    ax, ay = np.abs(local[:, 0]), np.abs(local[:, 1])
    in_outer = (ax < half[0] + wall + margin) & (ay < half[1] + wall + margin)
    in_inner = (ax < half[0] - margin) & (ay < half[1] - margin)
    height = (local[:, 2] < half[2] + margin) & (local[:, 2] > -half[2] - wall - margin)
    out: NDArray[np.bool_] = in_outer & ~in_inner & height
    return out


def _own_points(
    affordance: GraspAffordance, obstacles: SeenObstacles | None
) -> NDArray[np.float64] | None:
    """(K, 3) the seen points of the grasped object's segments, or None without a
    segmentation."""
    owns = [k for k in affordance.segments if k >= 0]
    if obstacles is None or obstacles.labels is None or not owns:
        return None
    own: NDArray[np.float64] = obstacles.points[np.isin(obstacles.labels, owns)]
    return own


def held_reach(
    affordance: GraspAffordance, obstacles: SeenObstacles | None, *, max_hang: float
) -> float:
    """How far the object to be grasped reaches from the grasp centre, as the camera saw
    its segment, m (0 without a segmentation), capped at ``max_hang``: until the lift an
    object held at one end may swing down by its whole length."""
    own = _own_points(affordance, obstacles)
    if own is None or not len(own):
        return 0.0
    reach = float(np.max(np.linalg.norm(own - affordance.position, axis=1)))
    return min(reach, max_hang)


def measure_held(
    robot: Robot,
    kinematics: ArmKinematics,
    arm: Arm,
    affordance: GraspAffordance,
    obstacles: SeenObstacles | None,
    *,
    held: HeldObject,
    max_hang: float,
) -> tuple[HeldObject, str | None]:
    """How far the lifted object reaches below and beside the TCP, from one camera frame
    (``ExecutorConfig.look_after_lift``), and what to log about it.

    Its points (:func:`held_points`, the robot's own body filtered out) give ``seen`` and
    ``points_tcp``; ``hang`` and ``side`` are the extent plus ``HELD_MARGIN``, capped at
    ``max_hang``, and ``hang`` at least as deep as the segment seen before the grasp.

    Args:
        robot: The robot, holding the object lifted with ``arm``.
        kinematics: The robot's self-model with the known boxes.
        arm: The arm holding the object.
        affordance: The grasp taken, robot frame.
        obstacles: What the camera saw before the grasp (its segment, if any).
        held: What is known so far; returned unchanged when nothing is measured.
        max_hang: Cap on the reach, m.

    Returns:
        What is known now, and the message for a "held" event (None: nothing to say, the hand
        is over no known box).
    """
    T_tcp = kinematics.fk(arm, np.asarray(robot.arm_joint_positions(arm), dtype=np.float64))
    p = T_tcp.translation
    box = kinematics.box_under(p)
    if box is None:
        return held, None
    frame = robot.capture()
    spheres = kinematics.body_spheres({a: robot.arm_joint_positions(a) for a in robot.arms})
    cloud = self_filter(
        frame.cloud_camera, frame.T_robot_camera, spheres, intrinsics=frame.intrinsics
    )
    near = held_points(frame.T_robot_camera.apply(cloud.points), p, rim_z=box.top_z)
    if near is None:
        return held, "the held object is not seen clear of the rim; kept the estimate"
    seen = held_extent(near, p)
    # As the hand holds it: rigid with the TCP (its swing is what HELD_MARGIN allows for).
    step = max(1, len(near) // _HELD_SAMPLES)
    points_tcp = T_tcp.inverse().apply(near[::step])
    down, side = seen
    # What the camera saw of the object before the grasp still hangs at least as far.
    own = _own_points(affordance, obstacles)
    if own is not None and len(own):
        down = max(down, float(affordance.position[2] - own[:, 2].min()))
    measured = HeldObject(
        hang=min(down + HELD_MARGIN, max_hang),
        side=min(side + HELD_MARGIN, max_hang),
        seen=seen,
        points_tcp=points_tcp,
    )
    return measured, f"the held object reaches {down:.3f} m below and {side:.3f} m beside the hand"


def held_as_it_lay(
    affordance: GraspAffordance, obstacles: SeenObstacles | None, T_robot_tcp_closed: SE3
) -> HeldObject | None:
    """The object as the camera saw it before the grasp, rigid in the hand that closed at
    ``T_robot_tcp_closed``: a lift straight up keeps it so unless it swings. ``hang`` and
    ``side`` are its extent from the TCP plus ``HELD_MARGIN``; None without its segment.

    The executor's fallback when the object is not seen after the lift: the segment's whole
    reach as the hang (``held_reach``) allows for any swing, and sometimes leaves no transport
    at all."""
    own = _own_points(affordance, obstacles)
    if own is None or not len(own):
        return None
    p = T_robot_tcp_closed.translation
    down, side = held_extent(own, p)
    step = max(1, len(own) // _HELD_SAMPLES)
    return HeldObject(
        hang=down + HELD_MARGIN,
        side=side + HELD_MARGIN,
        points_tcp=T_robot_tcp_closed.inverse().apply(own[::step]),
    )


def held_clash(
    kinematics: ArmKinematics, arm: Arm, q_path: NDArray[np.float64], held: HeldObject
) -> str | None:
    """Where a joint path (N, 8) of ``arm`` would sweep the held object into a known box's
    wall, or None when clear.

    Measured points (``points_tcp``), carried rigidly with the TCP, must keep ``HELD_MARGIN``
    from every wall; else the object reaches up to ``hang`` from the TCP (below it, or sideways
    as it swings), so within ``side`` of a wall (horizontally) the TCP must be ``hang`` above
    the rim.
    """
    if held.hang <= 0.0:
        return None
    if held.points_tcp is not None:
        return _held_points_clash(kinematics, arm, q_path, held.points_tcp)
    reach = held.side + kinematics.config.wall + HELD_MARGIN
    for q in q_path:
        p = kinematics.fk(arm, q).translation
        for name, box in kinematics.boxes.items():
            near_wall = abs(float(box.wall_distance(p[None])[0])) < reach
            if near_wall and p[2] - held.hang < box.top_z + HELD_MARGIN:
                return (
                    f"the held object (reach {held.hang:.2f} m) would meet the {name} "
                    f"box's wall with the TCP at {np.round(p, 3).tolist()}"
                )
    return None


def _held_points_clash(
    kinematics: ArmKinematics,
    arm: Arm,
    q_path: NDArray[np.float64],
    points_tcp: NDArray[np.float64],
) -> str | None:
    wall = kinematics.config.wall
    for q in q_path:
        T = kinematics.fk(arm, q)
        pts = T.apply(points_tcp)
        for name, box in kinematics.boxes.items():
            hit = wall_crossing(box, pts, wall=wall, margin=HELD_MARGIN)
            if hit.any():
                p = np.round(pts[hit][0], 3).tolist()
                return (
                    f"the held object would meet the {name} box's wall at {p} with the "
                    f"TCP at {np.round(T.translation, 3).tolist()}"
                )
    return None
