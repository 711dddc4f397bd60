"""Via-Point Movement Primitives (Zhou, Gao and Asfour, IROS 2019), by hand: the field has no
maintained Python version.

A phase ``x`` runs from 1 (start) to 0 (end). The trajectory is an elementary trajectory plus a
learned shape term, ``y(x) = h(x) + f(x)``, with ``f(x) = Σ_k ψ_k(x) w_k`` on Gaussian kernels.
``h`` is piecewise minimum-jerk (quintic) through the via-points, each shifted by ``-f(x_v)``,
so that ``y(x_v) = y_v`` holds exactly while ``f`` keeps the demonstrated shape. Start and goal are
via-points at ``x = 1`` and ``x = 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from affordgrasp.errors import InputError


@dataclass(frozen=True, kw_only=True)
class VMPConfig:
    """Shape-term settings.

    Attributes:
        n_kernels: Number of Gaussian kernels over the phase.
        sigma: Kernel width in phase units (phase spans [0, 1]).
        ridge: Ridge regulariser of the least-squares weight fit.
    """

    n_kernels: int = 20
    sigma: float = 0.05
    ridge: float = 1e-6

    def __post_init__(self) -> None:
        if self.n_kernels < 1:
            raise InputError(f"VMPConfig.n_kernels must be >= 1, got {self.n_kernels}")
        if not self.sigma > 0:
            raise InputError(f"VMPConfig.sigma must be > 0, got {self.sigma}")
        if self.ridge < 0:
            raise InputError(f"VMPConfig.ridge must be >= 0, got {self.ridge}")


def _quintic(s: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Minimum-jerk basis on s in [0, 1]: the four Hermite blends for p0, p1, v0, v1 (acc 0)."""
    s3, s4, s5 = s**3, s**4, s**5
    b_p1 = 10 * s3 - 15 * s4 + 6 * s5
    b_p0 = 1 - b_p1
    b_v0 = s - 6 * s3 + 8 * s4 - 3 * s5
    b_v1 = -4 * s3 + 7 * s4 - 3 * s5
    return b_p0, b_p1, b_v0, b_v1


class VMP:
    """A via-point movement primitive over ``D`` dimensions.

    Fit it to one or more demonstrations with :meth:`fit`, then :meth:`generate` trajectories
    with new start, goal and via-points.
    """

    def __init__(self, config: VMPConfig | None = None) -> None:
        self.config = config if config is not None else VMPConfig()
        n = self.config.n_kernels
        # Centres spread a little beyond [0, 1] so the ends are covered as well as the middle.
        self._centres = np.linspace(-0.05, 1.05, n)
        self.weights: NDArray[np.float64] | None = None
        self.demo_start: NDArray[np.float64] | None = None
        self.demo_goal: NDArray[np.float64] | None = None

    def __repr__(self) -> str:
        d = None if self.weights is None else self.weights.shape[1]
        return f"VMP(n_kernels={self.config.n_kernels}, sigma={self.config.sigma}, dims={d})"

    def _psi(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """(T, K) kernel activations at phases x (T,)."""
        d = x[:, None] - self._centres[None, :]
        out: NDArray[np.float64] = np.exp(-(d**2) / (2 * self.config.sigma**2))
        return out

    def shape(self, x: ArrayLike) -> NDArray[np.float64]:
        """The learned shape term f(x), (T, D), at phases x (T,)."""
        if self.weights is None:
            raise InputError("VMP is not fitted: call fit() with a demonstration first")
        out: NDArray[np.float64] = self._psi(np.atleast_1d(np.asarray(x, float))) @ self.weights
        return out

    def fit(self, demos: NDArray[np.floating] | Sequence[NDArray[np.floating]]) -> VMP:
        """Learn the shape from demonstrations sampled uniformly in time.

        Args:
            demos: One (T, D) array or a list of them (each may have its own T); positions in
                any unit, the same for all.
        """
        if isinstance(demos, np.ndarray) and demos.ndim == 2:
            arrs = [np.asarray(demos, dtype=np.float64)]
        else:
            arrs = [np.asarray(d, dtype=np.float64) for d in demos]
        if not arrs:
            raise InputError("VMP.fit needs at least one demonstration")
        D = arrs[0].shape[1] if arrs[0].ndim == 2 else -1
        rows_psi, rows_y = [], []
        for a in arrs:
            if a.ndim != 2 or a.shape[1] != D or len(a) < 3 or not np.all(np.isfinite(a)):
                raise InputError(
                    f"each demonstration must be a finite (T >= 3, D={D}) array, got {a.shape}"
                )
            x = np.linspace(1.0, 0.0, len(a))
            h = self._elementary(x, [(1.0, a[0]), (0.0, a[-1])], np.zeros((2, D)))
            rows_psi.append(self._psi(x))
            rows_y.append(a - h)
        Psi = np.concatenate(rows_psi)
        Y = np.concatenate(rows_y)
        K = Psi.shape[1]
        A = Psi.T @ Psi + self.config.ridge * np.eye(K)
        self.weights = np.asarray(np.linalg.solve(A, Psi.T @ Y), dtype=np.float64)
        self.demo_start = np.mean([a[0] for a in arrs], axis=0)
        self.demo_goal = np.mean([a[-1] for a in arrs], axis=0)
        return self

    @staticmethod
    def _elementary(
        x: NDArray[np.float64],
        points: list[tuple[float, NDArray[np.float64]]],
        end_velocity: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Piecewise quintic through ``points`` (phase, value), sorted from x = 1 down to x = 0.

        Interior velocities (d/ds, s = 1 - x) are the mean of the adjacent chord slopes, so the
        curve is C1; the accelerations at the knots are zero, so it is C2 too.
        """
        pts = sorted(points, key=lambda p: -p[0])
        s_knots = np.array([1.0 - p[0] for p in pts])
        y_knots = np.stack([np.asarray(p[1], float) for p in pts])
        slopes = np.diff(y_knots, axis=0) / np.diff(s_knots)[:, None]
        v = np.empty_like(y_knots)
        v[0], v[-1] = end_velocity[0], end_velocity[1]
        if len(pts) > 2:
            v[1:-1] = 0.5 * (slopes[:-1] + slopes[1:])
        s = 1.0 - x
        seg = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, len(pts) - 2)
        ds = s_knots[seg + 1] - s_knots[seg]
        u = (s - s_knots[seg]) / ds
        b_p0, b_p1, b_v0, b_v1 = _quintic(u)
        out: NDArray[np.float64] = (
            b_p0[:, None] * y_knots[seg]
            + b_p1[:, None] * y_knots[seg + 1]
            + (b_v0 * ds)[:, None] * v[seg]
            + (b_v1 * ds)[:, None] * v[seg + 1]
        )
        return out

    def generate(
        self,
        n_samples: int,
        *,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        via_points: Sequence[tuple[float, ArrayLike]] = (),
    ) -> NDArray[np.float64]:
        """A trajectory of ``n_samples`` points from ``start`` to ``goal`` through via-points.

        Args:
            n_samples: Number of samples, uniform in phase from x = 1 to x = 0.
            start: (D,) start; default the demonstration's.
            goal: (D,) goal; default the demonstration's.
            via_points: (phase in (0, 1), (D,) position) pairs the trajectory passes through.

        Returns:
            (n_samples, D) positions; exactly ``start`` at x = 1, ``goal`` at x = 0 and each
            via-point at its phase (when that phase is on the sample grid, else at that phase of
            :meth:`at`).
        """
        if n_samples < 2:
            raise InputError(f"n_samples must be >= 2, got {n_samples}")
        return self.at(
            np.linspace(1.0, 0.0, n_samples), start=start, goal=goal, via_points=via_points
        )

    def at(
        self,
        x: ArrayLike,
        *,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        via_points: Sequence[tuple[float, ArrayLike]] = (),
    ) -> NDArray[np.float64]:
        """Trajectory positions (T, D) at phases x (T,) in [0, 1]; see :meth:`generate`."""
        if self.weights is None or self.demo_start is None or self.demo_goal is None:
            raise InputError("VMP is not fitted: call fit() with a demonstration first")
        D = self.weights.shape[1]
        y0 = self.demo_start if start is None else np.asarray(start, float).reshape(D)
        g = self.demo_goal if goal is None else np.asarray(goal, float).reshape(D)
        knots: list[tuple[float, NDArray[np.float64]]] = [(1.0, y0), (0.0, g)]
        for xv, yv in via_points:
            xv = float(xv)
            if not 0.0 < xv < 1.0:
                raise InputError(f"via-point phase must lie strictly in (0, 1), got {xv}")
            if any(abs(xv - k[0]) < 1e-6 for k in knots):
                raise InputError(f"two via-points share the phase {xv}")
            knots.append((xv, np.asarray(yv, float).reshape(D)))
        # Shift each knot by the shape term there, so that h + f passes through it exactly.
        shifted = [(xk, yk - self.shape(np.array([xk]))[0]) for xk, yk in knots]
        xs = np.clip(np.atleast_1d(np.asarray(x, float)), 0.0, 1.0)
        return self._elementary(xs, shifted, np.zeros((2, D))) + self.shape(xs)
