"""The simulated ARMAR-6 behind the ``Robot`` protocol: what the grasping loop may know.

``SimRobot`` reads only what a real robot has (head-camera frames, joint encoders, the wrist
force-torque sensors, hand closure, its clock) and commands only what a real robot takes
(joint position targets, hand closure). ``wait`` advances the physics; every object moves by
contact and friction alone. Nothing here reads object poses.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.robot import ARMS, Arm, CameraFrame
from affordgrasp.sim import robot as armar
from affordgrasp.sim.camera import DepthNoise, RGBDCamera
from affordgrasp.sim.cell import ROBOT_PREFIX, Cell

if TYPE_CHECKING:
    from affordgrasp.sim.camera import RGBDFrame

TickCallback = Callable[["SimRobot"], None]


class SimRobot:
    """ARMAR-6 in a :class:`~affordgrasp.sim.cell.Cell` built with ``CellConfig(robot=True)``.

    Time passes only in :meth:`wait`, in control ticks of ``control_dt``; after each tick the
    callbacks added with :meth:`add_tick_callback` run (a viewer, a recorder, or a scripted
    operator who sets an abort flag the executor polls).

    Args:
        cell: The work cell with the robot attached (prefix ``armar6/``).
        camera_noise_seed: Seeds the head camera's depth noise.
        control_dt: Length of one control tick, s (a multiple of the physics timestep).
        camera_noise: Depth noise model; default :class:`~affordgrasp.sim.camera.DepthNoise`.
    """

    arms: tuple[Arm, ...] = ARMS

    def __init__(
        self,
        cell: Cell,
        *,
        camera_noise_seed: int = 0,
        control_dt: float = 0.01,
        camera_noise: DepthNoise | None = None,
    ) -> None:
        if not cell.config.robot:
            raise InputError(
                "SimRobot needs a cell with the robot: build it with CellConfig(robot=True)"
            )
        timestep = float(cell.model.opt.timestep)
        steps = round(control_dt / timestep)
        if steps < 1 or abs(steps * timestep - control_dt) > 1e-9:
            raise InputError(
                f"control_dt ({control_dt} s) must be a positive multiple of the physics "
                f"timestep ({timestep} s)"
            )
        self.cell = cell
        self.model = cell.model
        self.data = cell.data
        self.control_dt = float(control_dt)
        self._steps_per_tick = steps
        self.layout = armar.ArmarLayout(prefix=ROBOT_PREFIX)
        m = self.model
        self._qadr = {}
        self._arm_act = {}
        self._hand_act = {}
        self._ctrl_lo = {}
        self._ctrl_hi = {}
        for arm in ARMS:
            joints = self.layout.arm_joints(arm)
            self._qadr[arm] = np.array([m.joint(j).qposadr[0] for j in joints])
            acts = np.array([m.actuator(a).id for a in self.layout.arm_actuators(arm)])
            self._arm_act[arm] = acts
            limited = m.actuator_ctrllimited[acts].astype(bool)
            self._ctrl_lo[arm] = np.where(limited, m.actuator_ctrlrange[acts, 0], -np.inf)
            self._ctrl_hi[arm] = np.where(limited, m.actuator_ctrlrange[acts, 1], np.inf)
            self._hand_act[arm] = np.array(
                [m.actuator(a).id for a in self.layout.hand_actuators(arm)]
            )
        self._rng = np.random.default_rng(camera_noise_seed)
        self._noise = camera_noise
        self._camera: RGBDCamera | None = None
        self._callbacks: list[TickCallback] = []

    def __repr__(self) -> str:
        return f"SimRobot(t={self.time():.3f} s, control_dt={self.control_dt} s)"

    # --- clock and ticks ------------------------------------------------------------------------

    def time(self) -> float:
        """Simulated time, s."""
        return float(self.data.time)

    def wait(self, duration: float) -> None:
        """Step the physics for ``duration`` s (rounded to whole control ticks, at least one)
        while the servos track their targets; tick callbacks run after every tick."""
        if not (np.isfinite(duration) and duration >= 0):
            raise InputError(f"wait duration must be >= 0 s, got {duration}")
        ticks = max(1, round(duration / self.control_dt))
        for _ in range(ticks):
            mujoco.mj_step(self.model, self.data, nstep=self._steps_per_tick)
            for callback in tuple(self._callbacks):
                callback(self)

    def add_tick_callback(self, callback: TickCallback) -> Callable[[], None]:
        """Run ``callback(robot)`` after every control tick; returns a function removing it."""
        self._callbacks.append(callback)

        def remove() -> None:
            if callback in self._callbacks:
                self._callbacks.remove(callback)

        return remove

    # --- camera -------------------------------------------------------------------------------

    def capture_rgbd(self) -> RGBDFrame:
        """One noisy head-camera frame as the simulator renders it (depth image and colour)."""
        if self._camera is None:
            self._camera = RGBDCamera(self.model, self.cell.camera, noise=self._noise)
        return self._camera.capture(self.data, self._rng)

    def capture(self) -> CameraFrame:
        """Grab one head-camera frame: valid points in the camera frame, the camera's pose from
        the head's kinematics, the colour image, the capture time."""
        frame = self.capture_rgbd()
        return CameraFrame(
            cloud_camera=frame.to_point_cloud(frame="camera"),
            T_robot_camera=frame.T_robot_camera,
            intrinsics=frame.intrinsics,
            rgb=Image.fromarray(frame.rgb),
            stamp=frame.time,
        )

    # --- arms ---------------------------------------------------------------------------------

    def arm_joint_positions(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) measured joint positions of ``arm``, rad, shoulder to wrist."""
        out: NDArray[np.float64] = self.data.qpos[self._qadr[_check(arm)]].copy()
        return out

    def arm_joint_targets(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) joint position targets currently commanded to ``arm``, rad."""
        out: NDArray[np.float64] = self.data.ctrl[self._arm_act[_check(arm)]].copy()
        return out

    def set_arm_targets(self, arm: Arm, q: ArrayLike) -> None:
        """(8,) joint position targets of ``arm``, rad; clipped to the joints' ranges."""
        arm = _check(arm)
        target = np.asarray(q, dtype=np.float64).reshape(-1)
        if target.shape != (8,) or not np.all(np.isfinite(target)):
            raise InputError(f"arm targets must be 8 finite values (rad), got {target!r}")
        self.data.ctrl[self._arm_act[arm]] = np.clip(target, self._ctrl_lo[arm], self._ctrl_hi[arm])

    def tcp_pose(self, arm: Arm) -> SE3:
        """TCP pose of ``arm`` from the measured joint positions (forward kinematics)."""
        return armar.T_robot_tcp(self.model, self.data, _check(arm), layout=self.layout)

    def wrist_wrench(self, arm: Arm) -> NDArray[np.float64]:
        """(6,) force (N) then torque (N m) the arm exerts on ``arm``'s hand, robot frame."""
        force, torque = armar.wrist_wrench(self.model, self.data, _check(arm), layout=self.layout)
        return np.concatenate([force, torque])

    # --- hands --------------------------------------------------------------------------------

    def set_hand(self, arm: Arm, closure: float) -> None:
        """Command ``arm``'s hand: 0 = open, 1 = fully closed (every actuator alike)."""
        c = float(closure)
        if not np.isfinite(c):
            raise InputError(f"hand closure must be finite, got {closure}")
        self.data.ctrl[self._hand_act[_check(arm)]] = np.clip(c, 0.0, 1.0)

    def hand_command(self, arm: Arm) -> float:
        """Closure currently commanded to ``arm``'s hand, in [0, 1]."""
        return float(self.data.ctrl[self._hand_act[_check(arm)]].max())

    def hand_closure(self, arm: Arm) -> float:
        """Measured closure of ``arm``'s hand in [0, 1]: its least closed finger group."""
        return float(
            min(armar.hand_closure(self.model, self.data, _check(arm), layout=self.layout))
        )


def _check(arm: str) -> Arm:
    if arm not in ARMS:
        raise InputError(f"arm must be 'right' or 'left', got {arm!r}")
    return arm
