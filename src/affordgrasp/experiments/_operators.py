"""Scripted operators for batch runs of the manual and semi-autonomous modes.

They stand in for a person at the console, so they may read simulator ground truth where a
person reads the scene with their eyes and understanding: which pixels and points belong to
which object, and what lies on top of what. They live here, beside the referee, never on the
robot side; the robot loop sees only their decisions. Each says below what it sees, what it
knows and how it errs.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from affordgrasp.affordances import GraspAffordance
from affordgrasp.errors import InputError
from affordgrasp.loop import (
    Choose,
    Clear,
    Decision,
    DrawLine,
    LoopEvent,
    Offer,
    Stop,
    SwitchMode,
)

__all__ = ["ScriptedOperator"]


class ScriptedOperator:
    """A careful operator, scripted: draws lines in the manual mode, chooses ids in the
    semi-autonomous mode, and never interrupts the autonomous mode nor aborts.

    **Manual mode (paper step II).** It sees the look's camera image as a person does, with
    the objects told apart: a segmentation render of the head camera at the look (ground
    truth). It takes the topmost visible object in the box first (the highest top, from ground
    truth), as a person clears a pile from the top, and draws a straight line over it where
    the hand has the most room: through the visible pixel, within the middle
    ``middle_fraction`` of the object's extent along its first principal axis, whose point
    lies farthest from the box's walls (to the centimetre; the nearest the pixels' centroid
    among equals), along the first principal axis of the object's pixels around that one (one
    leg of an elbow or a tee), over ``line_fraction`` of the object's extent (at most
    ``max_line_px``); a retry on the same object draws over another part of it, a quarter of
    its extent to either side. Both ends get Gaussian pixel noise (``pixel_noise``). After
    ``max_tries`` failed executions on one object it gives up on it. When the robot answers
    that it cannot take the grasp at all (it reads the robot's account of each execution, as a
    person at the console does), it puts that object off and tries the others first, until an
    object is placed (the pile has changed); when every visible object is given up on, it
    stops. The pull the robot offers (an object dragged away from a wall, beyond the paper) it
    takes when the pull is on an object it has given up on or put off (it forgets that
    object's failures, since it moves), or when it has nothing else to try first.

    **Semi-autonomous mode (paper step IV), an expert model.** It sees the labelled
    affordances, green and red, and knows from ground truth on which object each green one lies
    (the object seen in the segmentation render around the grasp centre's pixel, ``window``
    pixels either way) and which objects have nothing above them. It chooses a green grasp on
    the highest free object, the one nearest that object's centre of mass (horizontally), so
    the object does not tip out of the hand; objects it failed on ``max_tries``
    times come last. With probability ``error_rate`` it errs: it chooses a green affordance at
    random instead. When no affordance is green it takes the pull the robot offers, if any
    (beyond the paper), else clears once and looks again, and stops if still none is green.

    Args:
        cell: The simulated cell (ground truth).
        seed: Seeds the pixel noise and the errors.
        error_rate: Probability of a random green choice in the semi-autonomous mode.
        pixel_noise: Standard deviation of a line's end points, pixels.
        max_tries: Failed executions on one object before it is tried last (or given up).
        line_fraction: A manual line's length, as a fraction of the object's visible extent.
        middle_fraction: The middle part of the object, as a fraction of its extent, where
            the manual line's centre is chosen.
    """

    def __init__(
        self,
        cell: Any,
        *,
        seed: int = 0,
        error_rate: float = 0.1,
        pixel_noise: float = 2.0,
        max_tries: int = 3,
        line_fraction: float = 0.6,
        middle_fraction: float = 0.6,
        max_line_px: float = 60.0,
        window: int = 3,
        min_pixels: int = 150,
    ) -> None:
        if not 0.0 <= error_rate <= 1.0:
            raise InputError(f"error_rate must be in [0, 1], got {error_rate}")
        if pixel_noise < 0 or max_tries < 1:
            raise InputError("pixel_noise must be >= 0 and max_tries >= 1")
        for name, value in (("line_fraction", line_fraction), ("middle_fraction", middle_fraction)):
            if not 0.0 < value <= 1.0:
                raise InputError(f"{name} must be in (0, 1], got {value}")
        self.cell = cell
        self.rng = np.random.default_rng(seed)
        self.error_rate = error_rate
        self.pixel_noise = pixel_noise
        self.max_tries = max_tries
        self.line_fraction = line_fraction
        self.middle_fraction = middle_fraction
        self.max_line_px = max_line_px
        self.window = window
        self.min_pixels = min_pixels
        self.failures: Counter[int] = Counter()  # object index -> failed executions on it
        self.deferred: set[int] = set()  # objects the robot could not take since the pile changed
        self._target: int | None = None  # the object of the last decision
        self._cleared = False
        self._camera: Any = None

    def __repr__(self) -> str:
        return f"ScriptedOperator(error_rate={self.error_rate}, pixel_noise={self.pixel_noise})"

    # --- the Operator protocol ----------------------------------------------------------------

    def decide(self, offer: Offer) -> Decision:
        if offer.mode == "manual":
            return self._line(offer)
        return self._choose(offer)

    def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
        return None

    def should_abort(self) -> bool:
        return False

    def notify(self, event: LoopEvent) -> None:
        if event.kind == "refused" and self._target is not None:
            self.failures[self._target] += 1  # its line gave no grasp: draw elsewhere
            self._target = None
        if event.kind == "execution" and self._target is not None:
            if event.detail.startswith("placed"):
                # The pile changed: what could not be taken before may be now.
                self.deferred.clear()
            else:
                self.failures[self._target] += 1
                if "cannot take the grasp" in event.detail:
                    # The robot said at once that it cannot: another spot on the same object,
                    # by the same walls, would fare no better until the pile changes, so the
                    # others come first.
                    self.deferred.add(self._target)
            self._target = None

    # --- ground truth ---------------------------------------------------------------------

    def _in_box(self) -> list[int]:
        return [i for i, s in enumerate(self.cell.object_states()) if s.in_box]

    def _tops(self) -> dict[int, float]:
        states = self.cell.object_states()
        return {i: float(states[i].aabb_max[2]) for i in self._in_box()}

    def _object_image(self, offer: Offer) -> NDArray[np.int64]:
        """(H, W) the object index seen at each pixel of the look's camera, -1 elsewhere."""
        from affordgrasp.sim.camera import RGBDCamera

        if self._camera is None:
            w, h = offer.frame.intrinsics.width, offer.frame.intrinsics.height
            self._camera = RGBDCamera(
                self.cell.model, self.cell.camera, width=w, height=h, colour=False
            )
        geoms = self._camera.render_segmentation(self.cell.data)
        owner = self.cell.object_of_geom()
        out: NDArray[np.int64] = np.where(geoms >= 0, owner[np.maximum(geoms, 0)], -1)
        return out

    def _object_pixels(self, objects: NDArray[np.int64]) -> dict[int, NDArray[np.float64]]:
        """Object index -> (K, 2) its visible (u, v) pixels in ``objects`` (the look's object
        image), for the objects in the box seen on ``min_pixels`` or more."""
        out = {}
        for i in self._in_box():
            v, u = np.nonzero(objects == i)
            if len(u) >= self.min_pixels:
                out[i] = np.column_stack([u, v]).astype(np.float64)
        return out

    # --- manual: a line over the topmost object -------------------------------------------

    def _line(self, offer: Offer) -> Decision:
        objects = self._object_image(offer)
        pixels = self._object_pixels(objects)
        tops = self._tops()

        def given_up(i: int) -> bool:
            return self.failures[i] >= self.max_tries

        order = sorted(pixels, key=lambda i: (given_up(i), i in self.deferred, -tops[i]))
        if offer.pulls:
            # The robot offers to drag something off a wall: taken when it is an object the
            # operator has given up on or put off for now, or when every object is.
            box = set(self._in_box())
            pulled = self._object_at(offer, objects, offer.pulls[0].pull.contact, box)
            stuck = not order or given_up(order[0]) or order[0] in self.deferred
            if stuck or (pulled is not None and (given_up(pulled) or pulled in self.deferred)):
                if pulled is not None:
                    self.failures[pulled] = 0
                    self.deferred.discard(pulled)
                else:
                    self.failures.clear()
                    self.deferred.clear()
                return Choose(offer.pulls[0].id)
        if not order or given_up(order[0]):
            return Stop("the operator gives up on what is left")
        i = order[0]
        ends = self._draw(offer, pixels[i], self.failures[i])
        ends = ends + self.rng.normal(0.0, self.pixel_noise, ends.shape)
        self._target = i
        return DrawLine.of(ends)

    def _draw(self, offer: Offer, uv: NDArray[np.float64], tries: int) -> NDArray[np.float64]:
        """(2, 2) the ends of the line over an object seen at the pixels ``uv`` (K, 2), after
        ``tries`` failed executions on it, before the pixel noise."""
        centre = uv.mean(axis=0)
        _, _, vt = np.linalg.svd(uv - centre, full_matrices=False)
        along = (uv - centre) @ vt[0]
        extent = float(np.ptp(along))
        # Over the middle of the object, where it has the most room from the box's walls (a
        # person sees the walls the hand must pass), the nearest its centroid among equals.
        middle = np.abs(along - np.median(along)) <= self.middle_fraction * extent / 2
        room = np.round(self._room(offer, uv), 2)  # cm steps: equal room is equal
        room[~middle] = -np.inf
        near = np.linalg.norm(uv - centre, axis=1)
        mid = uv[int(np.lexsort((near, -room))[0])]
        # A retry draws over another part of the object: a quarter of its extent to one side,
        # then to the other, then the chosen spot again.
        shift = (0.0, -0.25, 0.25)[tries % 3] * extent
        if shift:
            want = mid + shift * vt[0]
            mid = uv[int(np.argmin(np.linalg.norm(uv - want, axis=1)))]
        return self._line_through(uv, mid, extent, vt[0])

    def _line_through(
        self,
        uv: NDArray[np.float64],
        mid: NDArray[np.float64],
        extent: float,
        axis: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """(2, 2) a line centred on the pixel ``mid`` of the object seen at ``uv`` (K, 2),
        along the object's pixels around it (one leg of an elbow or a tee; ``axis``, the whole
        object's, when too few), over ``line_fraction`` of its ``extent`` (pixels)."""
        half = min(self.line_fraction * extent, self.max_line_px) / 2
        local = uv[np.linalg.norm(uv - mid, axis=1) <= max(half, 1.0)]
        if len(local) >= 3:
            _, _, vt_local = np.linalg.svd(local - local.mean(axis=0), full_matrices=False)
            axis = vt_local[0]
        return np.array([mid - half * axis, mid + half * axis])

    def _room(self, offer: Offer, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K,) horizontal distance from the point seen at each pixel ``uv`` (K, 2) to the
        nearest wall of the source box, m; -inf where the camera saw no depth."""
        cloud = offer.cloud_robot
        out = np.full(len(uv), -np.inf)
        if cloud.pixels is None or len(cloud.points) == 0:
            return out
        w, h = offer.frame.intrinsics.width, offer.frame.intrinsics.height
        index = np.full((h, w), -1, dtype=np.int64)
        px = np.asarray(cloud.pixels, dtype=np.int64)
        index[px[:, 1], px[:, 0]] = np.arange(len(px))
        k = index[uv[:, 1].astype(np.int64), uv[:, 0].astype(np.int64)]
        seen = k >= 0
        box = self.cell.source_box
        lo = np.asarray(box.center[:2]) - np.asarray(box.size[:2]) / 2
        hi = np.asarray(box.center[:2]) + np.asarray(box.size[:2]) / 2
        xy = np.asarray(cloud.points, dtype=np.float64)[k[seen], :2]
        out[seen] = np.minimum(xy - lo, hi - xy).min(axis=1)
        return out

    # --- semi-autonomous: the expert's choice ---------------------------------------------

    def _choose(self, offer: Offer) -> Decision:
        green = [a for a in offer.affordances if a.labels is not None and a.labels.feasible]
        if not green and offer.pulls:
            self._cleared = False
            return Choose(offer.pulls[0].id)  # the robot offers to drag something off a wall
        if not green:
            if self._cleared:
                self._cleared = False
                return Stop("no affordance is green")
            self._cleared = True
            return Clear()
        self._cleared = False
        on = self._objects_of(offer, green)
        if self.rng.random() < self.error_rate:
            a = green[int(self.rng.integers(len(green)))]
            self._target = on.get(a.id)
            return Choose(a.id)
        tops = self._tops()
        free = self._free(list(tops))
        states = self.cell.object_states()

        def key(a: GraspAffordance) -> tuple[float, ...]:
            i = on.get(a.id)
            if i is None:
                return (2.0, 1.0, 0.0, 0.0)  # on no object: last
            com = np.asarray(states[i].com, dtype=np.float64)
            off = float(np.linalg.norm(com[:2] - a.position[:2]))  # the lever it would tip by
            return (float(self.failures[i] >= self.max_tries), float(i not in free), -tops[i], off)

        a = min(green, key=key)
        self._target = on.get(a.id)
        return Choose(a.id)

    def _objects_of(self, offer: Offer, affordances: list[GraspAffordance]) -> dict[int, int]:
        """Affordance id -> the object seen where its grasp centre is in the camera image."""
        objects = self._object_image(offer)
        box = set(self._in_box())
        out = {}
        for a in affordances:
            i = self._object_at(offer, objects, a.position, box)
            if i is not None:
                out[a.id] = i
        return out

    def _object_at(
        self,
        offer: Offer,
        objects: NDArray[np.int64],
        point: NDArray[np.float64],
        box: set[int],
    ) -> int | None:
        """The object of ``box`` (indices) seen most where ``point`` (robot frame) is in the
        camera image, within ``window`` pixels, if any."""
        h, w = objects.shape
        T_camera_robot = offer.frame.T_robot_camera.inverse()
        u, v = offer.frame.intrinsics.project(T_camera_robot.apply(np.asarray(point)[None]))[0]
        if not (np.isfinite(u) and np.isfinite(v)):
            return None
        u0, v0, r = round(float(u)), round(float(v)), self.window
        patch = objects[max(v0 - r, 0) : min(v0 + r + 1, h), max(u0 - r, 0) : min(u0 + r + 1, w)]
        seen = Counter(int(k) for k in patch.ravel() if k in box)
        return seen.most_common(1)[0][0] if seen else None

    def _free(self, idx: list[int]) -> set[int]:
        """The objects with no other object above them: none whose bounding box overlaps theirs
        across and whose centre of mass is higher than their top less 1 cm."""
        states = self.cell.object_states()
        free = set()
        for i in idx:
            lo, hi = states[i].aabb_min, states[i].aabb_max
            covered = any(
                j != i
                and states[j].aabb_min[0] < hi[0] - 0.01
                and states[j].aabb_max[0] > lo[0] + 0.01
                and states[j].aabb_min[1] < hi[1] - 0.01
                and states[j].aabb_max[1] > lo[1] + 0.01
                and states[j].com[2] > hi[2] - 0.01
                for j in idx
            )
            if not covered:
                free.add(i)
        return free
