"""The simulated ARMAR-6 behind the ``Robot`` protocol: what the grasping loop may know.

``SimRobot`` reads only what a real robot has (head-camera frames, joint encoders with the
platform's odometry among them, the wrist force-torque sensors, hand closure, its clock) and
commands only what a real robot takes (joint position targets, a platform target pose, hand
closure). Poses it reports (camera, TCPs, the F/T sensors' frames) come from its own
kinematic model posed by its encoders, never from the simulator's bodies or cameras.
``wait`` advances the physics; the platform drives only through its joints' drives, and every
object moves by contact and friction alone. Nothing here reads object poses.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image

from affordgrasp.errors import InputError
from affordgrasp.geometry import SE3
from affordgrasp.robot import ARMS, BODY_JOINTS, Arm, CameraFrame
from affordgrasp.sim import robot as armar
from affordgrasp.sim.camera import DepthNoise, RGBDCamera
from affordgrasp.sim.cell import ROBOT_PREFIX, Cell

if TYPE_CHECKING:
    from affordgrasp.sim.camera import RGBDFrame

TickCallback = Callable[["SimRobot"], None]

# The platform rests at its target within these, m and rad (position, and per second speed).
BASE_ARRIVED_M = 1e-3
BASE_ARRIVED_RAD = 2e-3
# A platform this far behind its reference is held up by something (the drives' lag at full
# speed is 2 cm and 0.04 rad).
BASE_BLOCKED_M = 0.06
BASE_BLOCKED_RAD = 0.12


class SimRobot:
    """ARMAR-6 in a :class:`~affordgrasp.sim.cell.Cell` built with ``CellConfig(robot=True)``.

    Time passes only in :meth:`wait`, in control ticks of ``control_dt``; after each tick the
    callbacks added with :meth:`add_tick_callback` run (a viewer, a recorder, or a scripted
    operator who sets an abort flag the executor polls).

    In a cell with ``CellConfig(mobile_base=True)`` the platform's drives take a velocity each
    physics step from a :class:`~affordgrasp.sim.robot.BaseRamp` that leads the platform from
    where it is to its target under ``base_limits``; never commanded, the drives hold it where
    it started, the origin of the odometry frame. Otherwise the platform stands there fixed.

    The encoders behind the poses it reports are sampled when the simulator computes its
    kinematics, at the start of each tick's last physics step: the instant a rendered frame
    and the F/T readings show (at construction, the current joint positions).

    Args:
        cell: The work cell with the robot attached (prefix ``armar6/``).
        camera_noise_seed: Seeds the head camera's depth noise.
        control_dt: Length of one control tick, s (a multiple of the physics timestep).
        camera_noise: Depth noise model; default :class:`~affordgrasp.sim.camera.DepthNoise`.
        base_limits: The platform's speed and acceleration limits.
        colour: Draw the head camera's colour image. Off, frames carry ``rgb`` None and the
            cloud no colours, and a frame renders in a fraction of the time: for a robot whose
            camera images nobody looks at (perception measures depth only).
    """

    arms: tuple[Arm, ...] = ARMS

    def __init__(
        self,
        cell: Cell,
        *,
        camera_noise_seed: int = 0,
        control_dt: float = 0.01,
        camera_noise: DepthNoise | None = None,
        base_limits: armar.BaseLimits = armar.DEFAULT_BASE_LIMITS,
        colour: bool = True,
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
        self._colour = bool(colour)
        self._camera: RGBDCamera | None = None
        self._callbacks: list[TickCallback] = []
        self.mobile_base = bool(cell.config.mobile_base)
        """Whether the platform drives (``CellConfig.mobile_base``); else it stands at the
        origin of the odometry frame for good."""
        base = self.layout.base_joints if self.mobile_base else ()
        self._base_qadr = np.array([m.joint(j).qposadr[0] for j in base], dtype=np.int64)
        self._base_dofadr = np.array([m.joint(j).dofadr[0] for j in base], dtype=np.int64)
        self._base_act = np.array([m.actuator(j).id for j in base], dtype=np.int64)
        self._base_actadr = m.actuator_actadr[self._base_act].copy()
        self.base_limits = base_limits
        self._ramp = armar.BaseRamp(base_limits, self._base_setpoint(), self.time())
        self._base_driving = False
        # The robot's model of itself, posed by every robot joint's encoder (a fixed
        # platform's joints read 0).
        self._kinematics = armar.KinematicModel(hand=self.layout.hand)
        names = self._kinematics.joint_names
        present = [i for i, j in enumerate(names) if _has_joint(m, ROBOT_PREFIX + j)]
        self._encoder_dst = np.array(present, dtype=np.int64)
        self._encoder_src = np.array(
            [m.joint(ROBOT_PREFIX + names[i]).qposadr[0] for i in present], dtype=np.int64
        )
        self._encoders = np.zeros(len(names))
        self._sample_encoders()
        # joint_positions(): the body joints' encoders, by the URDF's names.
        ours = {urdf: our for our, urdf in armar.URDF_JOINT_NAMES.items()}
        self._body_index = np.array([names.index(ours[j]) for j in BODY_JOINTS], dtype=np.int64)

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
        m, d, n = self.model, self.data, self._steps_per_tick
        for _ in range(ticks):
            # Step by step while the platform drives, and once more to zero its command.
            if self._base_driving or np.any(d.ctrl[self._base_act] != 0.0):
                for i in range(n):
                    self._drive_base()
                    if i == n - 1:
                        self._sample_encoders()
                    mujoco.mj_step(m, d)
            else:
                if n > 1:
                    mujoco.mj_step(m, d, nstep=n - 1)
                self._sample_encoders()
                mujoco.mj_step(m, d)
            for callback in tuple(self._callbacks):
                callback(self)

    def _sample_encoders(self) -> None:
        self._encoders[self._encoder_dst] = self.data.qpos[self._encoder_src]
        self._kinematics_stale = True

    def _posed_kinematics(self) -> armar.KinematicModel:
        """The kinematic model at the last encoder sample."""
        if self._kinematics_stale:
            self._kinematics.set_joint_positions(self._encoders)
            self._kinematics_stale = False
        return self._kinematics

    def add_tick_callback(self, callback: TickCallback) -> Callable[[], None]:
        """Run ``callback(robot)`` after every control tick; returns a function removing it."""
        self._callbacks.append(callback)

        def remove() -> None:
            if callback in self._callbacks:
                self._callbacks.remove(callback)

        return remove

    # --- camera -------------------------------------------------------------------------------

    def capture_rgbd(self) -> RGBDFrame:
        """One noisy head-camera frame as the simulator renders it (depth image and colour),
        with the camera pose the robot's own kinematics give (``camera_pose``)."""
        if self._camera is None:
            self._camera = RGBDCamera(
                self.model, self.cell.camera, noise=self._noise, colour=self._colour
            )
        frame = self._camera.capture(self.data, self._rng)
        return dataclasses.replace(frame, T_robot_camera=self.camera_pose())

    def camera_pose(self) -> SE3:
        """Head camera's OpenCV frame (x right, y down, z forward) in the robot (odometry)
        frame, from the encoders of the platform, the torso and the head (kinematic model)."""
        return self._posed_kinematics().T_odom_camera()

    def capture(self) -> CameraFrame:
        """Grab one head-camera frame: valid points in the camera frame, the camera's pose from
        the robot's kinematics (platform odometry, torso, head), the colour image, the capture
        time."""
        frame = self.capture_rgbd()
        return CameraFrame(
            cloud_camera=frame.to_point_cloud(frame="camera"),
            T_robot_camera=frame.T_robot_camera,
            intrinsics=frame.intrinsics,
            rgb=None if frame.rgb is None else Image.fromarray(frame.rgb),
            stamp=frame.time,
        )

    # --- arms ---------------------------------------------------------------------------------

    def arm_joint_positions(self, arm: Arm) -> NDArray[np.float64]:
        """(8,) measured joint positions of ``arm``, rad, shoulder to wrist."""
        out: NDArray[np.float64] = self.data.qpos[self._qadr[_check(arm)]].copy()
        return out

    def joint_positions(self) -> dict[str, float]:
        """Every body joint's encoder (torso m, head and arms rad) by its URDF name
        (``affordgrasp.robot.BODY_JOINTS``), at the last encoder sample."""
        values = self._encoders[self._body_index]
        return {name: float(v) for name, v in zip(BODY_JOINTS, values, strict=True)}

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
        """TCP pose of ``arm`` in the robot (odometry) frame from the measured joint positions
        (forward kinematics of the kinematic model)."""
        return self._posed_kinematics().T_odom_site(armar.LAYOUT.tcp_site(_check(arm)))

    def wrist_wrench(self, arm: Arm) -> NDArray[np.float64]:
        """(6,) force (N) then torque (N m) the arm exerts on ``arm``'s hand, robot frame (the
        sensor's readings turned by the kinematic model's pose of the sensor)."""
        force, torque = armar.wrist_wrench_local(
            self.model, self.data, _check(arm), layout=self.layout
        )
        R_odom_site = self._posed_kinematics().R_odom_site(armar.LAYOUT.ft_site(arm))
        return np.concatenate([R_odom_site @ force, R_odom_site @ torque])

    # --- platform -----------------------------------------------------------------------------

    def base_pose(self) -> SE3:
        """Pose of the platform (robot base frame) in the odometry frame, from the encoders of
        its planar joints: translation (x, y, 0) m, rotation ``yaw`` rad about z."""
        x, y, yaw = self._base_measured()
        c, s = np.cos(yaw), np.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return SE3.from_rotation_and_translation(R, [x, y, 0.0])

    def base_velocity(self) -> NDArray[np.float64]:
        """(3,) measured velocity of the platform: vx, vy (m/s, odometry frame), yaw rate
        (rad/s)."""
        if not self.mobile_base:
            return np.zeros(3)
        out: NDArray[np.float64] = self.data.qvel[self._base_dofadr].copy()
        return out

    def base_target(self) -> NDArray[np.float64]:
        """(3,) the platform's current target: x, y (m), yaw (rad), odometry frame."""
        return self._ramp.target

    def set_base_target(self, x: float, y: float, yaw: float) -> None:
        """Drive the platform to ``x``, ``y`` (m), ``yaw`` (rad), odometry frame, clipped to the
        joints' ranges; it moves under ``base_limits`` while time passes in :meth:`wait`.

        A target set while the platform moves is reached after a stop at full deceleration.
        When the platform lags its reference by more than ``BASE_BLOCKED_M`` or
        ``BASE_BLOCKED_RAD`` (something stops it), the new motion starts from where it is.
        """
        goal = armar.clip_base_pose([x, y, yaw])
        if not self.mobile_base:
            raise InputError(
                "this cell's platform is fixed; build the cell with "
                "CellConfig(robot=True, mobile_base=True) to drive it"
            )
        if np.array_equal(goal, self._ramp.target):
            return
        measured = self._base_measured()
        lag = self._base_setpoint() - measured
        if np.hypot(lag[0], lag[1]) > BASE_BLOCKED_M or abs(lag[2]) > BASE_BLOCKED_RAD:
            # Held up: the setpoint comes back to the platform (it stops pushing) and the ramp
            # starts there, at rest. Otherwise the ramp goes on from its own state, where the
            # drives' setpoint is.
            self.data.act[self._base_actadr] = measured
            self._ramp = armar.BaseRamp(self.base_limits, measured, self.time())
        self._ramp.set_target(self.time(), goal)
        self._base_driving = True

    def base_moving(self) -> bool:
        """Whether the platform is on its way: its reference still moves, or it is not yet
        within ``BASE_ARRIVED_M`` and ``BASE_ARRIVED_RAD`` of its target and at rest."""
        if self._base_driving:
            return True
        error = self._ramp.target - self._base_measured()
        v = self.base_velocity()
        return bool(
            np.hypot(error[0], error[1]) > BASE_ARRIVED_M
            or abs(error[2]) > BASE_ARRIVED_RAD
            or np.hypot(v[0], v[1]) > BASE_ARRIVED_M
            or abs(v[2]) > BASE_ARRIVED_RAD
        )

    def _base_measured(self) -> NDArray[np.float64]:
        """(3,) the planar joints' encoders: x, y (m), yaw (rad)."""
        if not self.mobile_base:
            return np.zeros(3)
        out: NDArray[np.float64] = self.data.qpos[self._base_qadr].copy()
        return out

    def _base_setpoint(self) -> NDArray[np.float64]:
        """(3,) the drives' setpoints (the integrated velocity commands), m, m, rad."""
        if not self.mobile_base:
            return np.zeros(3)
        out: NDArray[np.float64] = self.data.act[self._base_actadr].copy()
        return out

    def _drive_base(self) -> None:
        """Velocity command of the next physics step: what takes the drives' setpoints to the
        ramp's pose at the end of the step; zero once the ramp rests at its target."""
        if not self._base_driving:
            self.data.ctrl[self._base_act] = 0.0
            return
        h = float(self.model.opt.timestep)
        t_next = self.time() + h
        pose, _ = self._ramp.sample(t_next)
        self.data.ctrl[self._base_act] = (pose - self._base_setpoint()) / h
        if self._ramp.finished(t_next):
            self._base_driving = False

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


def _has_joint(model: mujoco.MjModel, name: str) -> bool:
    return bool(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0)


def _check(arm: str) -> Arm:
    if arm not in ARMS:
        raise InputError(f"arm must be 'right' or 'left', got {arm!r}")
    return arm
