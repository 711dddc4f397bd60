from __future__ import annotations

import math
from dataclasses import dataclass, fields

from affordgrasp.errors import InputError


@dataclass(frozen=True, kw_only=True)
class ExtractorConfig:
    """How grasp candidates are placed on a segment and scored (step III, and step II's grasp).

    Attributes:
        interval: Spacing of the OOBB candidates along the segment's longest horizontal axis, m.
        end_margin: Least distance from a segment's end to its outermost candidate, m.
        slice_width: Thickness, along that axis, of the slice of points that gives a
            candidate's local width, top surface and normal, m.
        max_opening: Widest the hand opens (ARMAR-6: about 0.12), m.
        clearance: Added to the object's local extent to give the grasp's width, m.
        min_points: Segments with fewer points give no candidate.
        min_size: Segments whose longest horizontal extent is below this give no candidate, m.
        min_slice_points: Slices with fewer points give no candidate.
        equal_axes_tolerance: The two longest horizontal OOBB axes count as equal (and one is
            drawn at random) when they differ by at most this fraction of the longer, in [0, 1).
        max_tilt_deg: Largest tilt of the approach from straight down towards the local
            surface normal, degrees, in [0, 60]; 0 approaches every grasp vertically.
        push_depth: How far the grasp centre goes below the visible top surface along the
            approach, m; never more than half the height of the top above the box floor.
        max_surface_distance: A candidate whose centre ends up farther than this from every
            point of its slice is dropped, m.
        full_score_points: Segments with at least this many points get the full size score.
        ridge_band: Height of the top band of a segment too wide for the hand in every slice
            (a leaning plate, a wide canal): the band's ridge is grasped instead, m; 0 disables.
        edge_width: When even that band is too wide (a plate lying flat), the strips this wide
            along its two long edges are grasped, closing across the edge, m; 0 disables.
    """

    interval: float = 0.035
    end_margin: float = 0.015
    slice_width: float = 0.02
    max_opening: float = 0.12
    clearance: float = 0.01
    min_points: int = 20
    min_size: float = 0.01
    min_slice_points: int = 5
    equal_axes_tolerance: float = 0.1
    max_tilt_deg: float = 15.0
    push_depth: float = 0.01
    max_surface_distance: float = 0.02
    full_score_points: int = 200
    ridge_band: float = 0.02
    edge_width: float = 0.04

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"ExtractorConfig.{f.name} must be a finite number, got {v!r}")
        positive = ("interval", "slice_width", "max_opening", "max_surface_distance")
        for name in positive:
            if getattr(self, name) <= 0:
                raise InputError(f"ExtractorConfig.{name} must be > 0 m, got {getattr(self, name)}")
        for name in (
            "end_margin",
            "clearance",
            "min_size",
            "push_depth",
            "ridge_band",
            "edge_width",
        ):
            if getattr(self, name) < 0:
                raise InputError(
                    f"ExtractorConfig.{name} must be >= 0 m, got {getattr(self, name)}"
                )
        for name in ("min_points", "min_slice_points", "full_score_points"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise InputError(f"ExtractorConfig.{name} must be an integer >= 1, got {v!r}")
        if not 0 <= self.equal_axes_tolerance < 1:
            raise InputError(
                "ExtractorConfig.equal_axes_tolerance is a fraction in [0, 1), "
                f"got {self.equal_axes_tolerance}"
            )
        if not 0 <= self.max_tilt_deg <= 60:
            raise InputError(
                f"ExtractorConfig.max_tilt_deg must be in [0, 60] degrees, got {self.max_tilt_deg}"
            )
        if self.clearance >= self.max_opening:
            raise InputError(
                f"ExtractorConfig.clearance ({self.clearance} m) leaves no room in the hand's "
                f"opening ({self.max_opening} m)"
            )
