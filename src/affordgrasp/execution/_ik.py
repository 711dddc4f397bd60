"""Inverse kinematics of one arm with mink: a frame task on the TCP site with the joint-limit
constraint, iterated from the seed, then from home and from a seeded library of random
configurations whose TCP pose is nearest the target.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import mink
import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.execution._collision import Contact, collisions
from affordgrasp.execution._selfmodel import (
    N_ARM_JOINTS,
    ArmIKModel,
    KinematicsConfig,
    SelfModel,
    _armar,
    check_arm,
    q8,
)
from affordgrasp.geometry import SE3
from affordgrasp.robot import Arm

# A top-down grasp turned 180° about its approach (z) axis: the closing direction is sign-free.
R_FLIP_Z = np.diag([-1.0, -1.0, 1.0])

# Random configurations whose TCP poses seed IK restarts; the nearest in position plus this
# many metres per radian of rotation are tried first.
_LIBRARY_SIZE = 4000
_SEED_M_PER_RAD = 0.15

# Largest joint step, rad, between the IK solutions of two neighbouring poses (about 1 cm
# apart) of a Cartesian path: a larger one means the arm would jump between IK branches.
BRANCH_JUMP_RAD = 0.5


@dataclass(frozen=True)
class IKResult:
    """One inverse kinematics solution.

    Attributes:
        q: (8,) joint positions, rad, shoulder to wrist; the best found even on failure.
        success: Both errors within tolerance, joints within their limits.
        position_error_m: TCP position error at ``q``, m.
        rotation_error_rad: TCP rotation error at ``q``, rad.
        arm: The arm it was solved for.
        T_robot_tcp: The target actually solved (the 180° turned one when ``flipped``).
        flipped: The target was turned 180° about its z axis (``solve_ik(symmetric=True)``).
        iterations: mink steps over all seeds tried.
        reason: Why it failed, for messages; None on success.
        contacts: What the solution collides with (checked with ``avoid_collisions`` only).
    """

    q: NDArray[np.float64]
    success: bool
    position_error_m: float
    rotation_error_rad: float
    arm: Arm
    T_robot_tcp: SE3
    flipped: bool = False
    iterations: int = 0
    reason: str | None = None
    contacts: tuple[Contact, ...] = ()


@dataclass(frozen=True)
class SeedLibrary:
    """Random configurations of one arm with their TCP poses, for IK restarts, and its reach.

    Attributes:
        q: (L, 8) joint positions, rad.
        p: (L, 3) TCP positions, m, robot frame.
        rot: (L, 3, 3) TCP rotations, robot frame.
        base: (3,) the shoulder's position at zero joint positions, m, robot frame.
        reach: Farthest the TCP gets from ``base`` (with 5 % to spare), m.
    """

    q: NDArray[np.float64]
    p: NDArray[np.float64]
    rot: NDArray[np.float64]
    base: NDArray[np.float64]
    reach: float


def build_seed_library(ik: ArmIKModel, arm: Arm, rng: np.random.Generator) -> SeedLibrary:
    """``_LIBRARY_SIZE`` configurations of ``arm`` drawn from ``rng`` within the joint limits
    (continuous joints within ±π), and the arm's reach from its shoulder."""
    lo = np.where(ik.continuous, -np.pi, ik.lower)
    hi = np.where(ik.continuous, np.pi, ik.upper)
    data = mujoco.MjData(ik.model)
    shoulder = ik.model.body(_armar.LAYOUT.arm_bodies(arm)[1]).id
    mujoco.mj_kinematics(ik.model, data)
    base = data.xpos[shoulder].copy()
    qs = rng.uniform(lo, hi, size=(_LIBRARY_SIZE, N_ARM_JOINTS))
    ps = np.empty((_LIBRARY_SIZE, 3))
    Rs = np.empty((_LIBRARY_SIZE, 3, 3))
    for k, q in enumerate(qs):
        data.qpos[:] = q
        mujoco.mj_kinematics(ik.model, data)
        ps[k] = data.site_xpos[ik.site_id]
        Rs[k] = data.site_xmat[ik.site_id].reshape(3, 3)
    # Farthest the TCP gets from the shoulder: a cheap first test that rejects far targets.
    reach = float(np.max(np.linalg.norm(ps - base, axis=1))) * 1.05
    return SeedLibrary(q=qs, p=ps, rot=Rs, base=base, reach=reach)


def within_limits(ik: ArmIKModel, q: ArrayLike, tol: float = 1e-6) -> bool:
    """Whether ``q`` (8,), rad, is within ``ik``'s joint limits, up to ``tol`` rad."""
    qq = q8(q)
    return bool(np.all(qq >= ik.lower - tol) and np.all(qq <= ik.upper + tol))


def solve_ik(
    model: SelfModel,
    seeds: Mapping[Arm, SeedLibrary],
    arm: Arm,
    T_robot_tcp_target: SE3,
    *,
    q_seed: ArrayLike,
    symmetric: bool = False,
    restarts: int | None = None,
    avoid_collisions: bool = False,
    q_other: ArrayLike | None = None,
) -> IKResult:
    """Joint positions that put ``arm``'s TCP at ``T_robot_tcp_target``, within joint limits;
    see ``ArmKinematics.solve_ik`` for the arguments."""
    arm = check_arm(arm)
    seed = q8(q_seed)
    other = None if q_other is None else q8(q_other)
    targets = [(T_robot_tcp_target, False)]
    if symmetric:
        T_flip = SE3.from_rotation_and_translation(
            T_robot_tcp_target.rotation() @ R_FLIP_Z, T_robot_tcp_target.translation
        )
        targets.append((T_flip, True))
    library = seeds[arm]
    # From q_seed alone first (usually enough, and cheap); restarts only if that fails.
    results = [
        _solve(model, library, arm, T, seed, 0, flipped, avoid_collisions, other)
        for T, flipped in targets
    ]
    best = min(results, key=lambda r: _rank(r, seed))
    n_extra = model.config.restarts if restarts is None else restarts
    if (best.success and not best.contacts) or n_extra <= 0:
        return best
    results += [
        _solve(
            model, library, arm, T, seed, n_extra, flipped, avoid_collisions, other, skip_seed=True
        )
        for T, flipped in targets
    ]
    return min(results, key=lambda r: _rank(r, seed))


def _solve(
    model: SelfModel,
    library: SeedLibrary,
    arm: Arm,
    T_target: SE3,
    q_seed: NDArray[np.float64],
    restarts: int | None,
    flipped: bool,
    avoid_collisions: bool,
    q_other: NDArray[np.float64] | None,
    skip_seed: bool = False,
) -> IKResult:
    c = model.config
    ik = model.arms[arm]
    p_target = T_target.translation
    R_target = T_target.rotation()
    distance = float(np.linalg.norm(p_target - library.base))
    if distance > library.reach:
        return IKResult(
            q=q_seed.copy(),
            success=False,
            position_error_m=distance - library.reach,
            rotation_error_rad=0.0,
            arm=arm,
            T_robot_tcp=T_target,
            flipped=flipped,
            reason=(
                f"target is {distance:.2f} m from the {arm} shoulder, beyond the arm's "
                f"reach of {library.reach:.2f} m"
            ),
        )
    ik.task.set_target(mink.SE3(np.asarray(T_target.wxyz_xyz, dtype=np.float64).copy()))
    n_extra = c.restarts if restarts is None else restarts
    seeds = [] if skip_seed else [np.clip(q_seed, ik.lower, ik.upper)]
    seeds += _restart_seeds(library, model.home[arm], p_target, R_target, n_extra)
    best: IKResult | None = None
    total = 0
    for k, q0 in enumerate(seeds):
        q, ep, er, n = _iterate(ik, c, q0, p_target, R_target)
        total += n
        q = _wrap_near(q, q_seed, ik.continuous)
        ok = bool(ep <= c.position_tolerance and er <= c.rotation_tolerance)
        ok = ok and within_limits(ik, q, tol=1e-4)
        contacts: tuple[Contact, ...] = ()
        if ok and avoid_collisions:
            contacts = collisions(model, arm, q, q_other=q_other)
        reason = None
        if not ok:
            reason = (
                f"no IK solution for the {arm} arm: best has {ep * 1000:.1f} mm and "
                f"{np.rad2deg(er):.1f}° error (tolerance {c.position_tolerance * 1000:.1f} "
                f"mm, {np.rad2deg(c.rotation_tolerance):.1f}°)"
            )
        result = IKResult(q, ok, ep, er, arm, T_target, flipped, total, reason, contacts)
        if best is None or _rank(result, q_seed) < _rank(best, q_seed):
            best = result
        # Avoiding collisions, a restart's solution may sit on another branch far from
        # q_seed: try them all and keep the nearest collision-free one.
        if ok and not contacts and (not avoid_collisions or (k == 0 and not skip_seed)):
            break
    assert best is not None
    return replace(best, iterations=total)


def _restart_seeds(
    library: SeedLibrary,
    home: NDArray[np.float64],
    p_target: NDArray[np.float64],
    R_target: NDArray[np.float64],
    n: int,
) -> list[NDArray[np.float64]]:
    """Home, then the library configurations whose TCP pose is nearest the target."""
    if n <= 0:
        return []
    cos = (np.einsum("kij,ij->k", library.rot, R_target) - 1.0) / 2.0
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    d = np.linalg.norm(library.p - p_target, axis=1) + _SEED_M_PER_RAD * angle
    nearest = np.argsort(d)[: n - 1]
    return [home.copy(), *(library.q[i].copy() for i in nearest)]


def _iterate(
    ik: ArmIKModel,
    c: KinematicsConfig,
    q0: NDArray[np.float64],
    p_target: NDArray[np.float64],
    R_target: NDArray[np.float64],
) -> tuple[NDArray[np.float64], float, float, int]:
    """mink steps from ``q0`` until converged, stalled or out of iterations: (q, position
    error m, rotation error rad, steps)."""
    cfg = ik.configuration
    cfg.update(q0.copy())
    best_err = np.inf
    since_best = 0
    ep = er = np.inf
    n = 0
    for n in range(1, c.max_iterations + 1):
        ep, er = _pose_errors(cfg.data, ik.site_id, p_target, R_target)
        if ep <= c.position_tolerance and er <= c.rotation_tolerance:
            return cfg.q.copy(), ep, er, n - 1
        err = ep + 0.1 * er
        if err < 0.99 * best_err:
            best_err, since_best = err, 0
        else:
            since_best += 1
            if since_best >= c.stall_iterations:
                break
        try:
            v = mink.solve_ik(cfg, [ik.task], 1.0, c.solver, damping=1e-6, limits=ik.limits)
        except mink.NoSolutionFound:
            break
        cfg.integrate_inplace(v, 1.0)
    ep, er = _pose_errors(cfg.data, ik.site_id, p_target, R_target)
    return cfg.q.copy(), ep, er, n


def _rank(r: IKResult, seed: NDArray[np.float64]) -> tuple[int, float]:
    """Sort key of IK results: converged, then collision-free, then least joint motion."""
    if not r.success:
        return (2, r.position_error_m + 0.1 * r.rotation_error_rad)
    return (1 if r.contacts else 0, float(np.linalg.norm(r.q - seed)))


def _wrap_near(
    q: NDArray[np.float64], ref: NDArray[np.float64], continuous: NDArray[np.bool_]
) -> NDArray[np.float64]:
    out = q.copy()
    d = q[continuous] - ref[continuous]
    out[continuous] = ref[continuous] + (d + np.pi) % (2 * np.pi) - np.pi
    return out


def _pose_errors(
    data: mujoco.MjData, site: int, p_target: NDArray[np.float64], R_target: NDArray[np.float64]
) -> tuple[float, float]:
    ep = float(np.linalg.norm(data.site_xpos[site] - p_target))
    R = data.site_xmat[site].reshape(3, 3)
    cos = (np.trace(R_target.T @ R) - 1.0) / 2.0
    return ep, float(np.arccos(np.clip(cos, -1.0, 1.0)))


def rotation_angle(R_a: NDArray[np.float64], R_b: NDArray[np.float64]) -> float:
    """Angle, rad, of the rotation between two (3, 3) rotation matrices."""
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))
