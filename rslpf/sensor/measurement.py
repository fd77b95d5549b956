"""Measurement: one frame's RSL-Net output as a likelihood over poses (``docs/design.md``, the sensor
model contract).

A measurement holds a correlation surface over position offsets d = (d_x, d_y) (metres east
and north of the prior position, the crop centre) and rotation probabilities over an absolute
heading grid. Both are kept as log densities, per square metre and per radian, so that they
combine with other likelihoods (GNSS) correctly, each mixed with a uniform floor over the
search space (a mixture, not a clip) so that one bad frame cannot kill every particle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import logsumexp, ndtr

from ..errors import ShapeError
from ..geometry import as_poses, wrap_angle

__all__ = ["Measurement", "MeasurementSummary"]


def _parabolic_peak(values: np.ndarray, i: int) -> float:
    """Sub-sample offset in [-0.5, 0.5] of a peak at index i from its two neighbours."""
    if i <= 0 or i >= values.size - 1:
        return 0.0
    a, b, c = values[i - 1], values[i], values[i + 1]
    den = a - 2.0 * b + c
    if not np.isfinite(den) or den >= 0:
        return 0.0
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def _interp_regular(grid: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lower index, fractional weight and inside-mask of points x on a regular grid."""
    step = grid[1] - grid[0]
    u = (x - grid[0]) / step
    inside = (u >= 0) & (u <= grid.size - 1)
    i0 = np.clip(np.floor(u).astype(np.int64), 0, grid.size - 2)
    return i0, np.clip(u - i0, 0.0, 1.0), inside


@dataclass(frozen=True)
class Measurement:
    """One frame's likelihood.

    Attributes:
        prior_pose: (3,) the prior (x0, y0, theta0): the crop centre and heading-grid centre.
        grid_x: (Sx,) offsets d_x (m, east) of the surface's columns; regular, increasing.
        grid_y: (Sy,) offsets d_y (m, north) of the surface's rows; regular, increasing.
        log_surface: (Sy, Sx) log-density of d per m^2 (integrates to 1 over the grid).
        headings: (K,) absolute headings (rad) of the rotation grid, regular, increasing.
        rotation_probs: (K,) probability mass per heading bin (sums to 1).
        floor: weight of the uniform component of each mixture (position and heading).
        extras: free-form diagnostics (e.g. the soft-argmax, network timings).
    """

    prior_pose: np.ndarray
    grid_x: np.ndarray
    grid_y: np.ndarray
    log_surface: np.ndarray
    headings: np.ndarray
    rotation_probs: np.ndarray
    floor: float = 0.02
    extras: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        sy, sx = self.log_surface.shape
        if self.grid_x.shape != (sx,) or self.grid_y.shape != (sy,):
            raise ShapeError(
                f"Measurement: surface {self.log_surface.shape} does not match grids "
                f"{self.grid_x.shape}, {self.grid_y.shape}"
            )
        if self.headings.shape != self.rotation_probs.shape or self.headings.ndim != 1:
            raise ShapeError("Measurement: headings and rotation_probs must be (K,) arrays")
        if not (np.all(np.isfinite(self.log_surface) | (self.log_surface == -np.inf))):
            raise ShapeError("Measurement: log_surface contains NaN")

    # -- construction -------------------------------------------------------------------
    @staticmethod
    def from_scores(
        prior_pose: np.ndarray,
        grid_x: np.ndarray,
        grid_y: np.ndarray,
        surface_scores: np.ndarray,
        headings: np.ndarray,
        heading_scores: np.ndarray,
        temperature_xy: float = 1.0,
        temperature_theta: float = 1.0,
        floor: float = 0.02,
        extras: dict | None = None,
    ) -> Measurement:
        """Build from unnormalised log-scores (e.g. correlation logits), softmaxed with the
        calibrated temperatures: log p = score / T - logsumexp(score / T) - log(cell area)."""
        cell = abs(float(grid_x[1] - grid_x[0]) * float(grid_y[1] - grid_y[0]))
        s = np.asarray(surface_scores, np.float64) / temperature_xy
        log_surface = s - logsumexp(s) - np.log(cell)
        h = np.asarray(heading_scores, np.float64) / temperature_theta
        probs = np.exp(h - logsumexp(h))
        return Measurement(
            as_poses(prior_pose).copy(),
            np.asarray(grid_x, np.float64),
            np.asarray(grid_y, np.float64),
            log_surface,
            np.asarray(headings, np.float64),
            probs,
            floor,
            dict(extras or {}),
        )

    # -- geometry of the search space ----------------------------------------------------
    @property
    def cell_area(self) -> float:
        return abs(float(self.grid_x[1] - self.grid_x[0]) * float(self.grid_y[1] - self.grid_y[0]))

    @property
    def heading_step(self) -> float:
        return float(self.headings[1] - self.headings[0]) if self.headings.size > 1 else 2 * np.pi

    @property
    def search_area(self) -> float:
        """Area (m^2) of the position search space (cell-centred grid)."""
        return self.cell_area * self.log_surface.size

    @property
    def heading_span(self) -> float:
        return self.heading_step * self.headings.size

    @property
    def surface(self) -> np.ndarray:
        """The probability density surface (Sy, Sx) per m^2 (for plots)."""
        return np.exp(self.log_surface)

    # -- the likelihood ------------------------------------------------------------------
    def log_surface_at(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The log-surface (per m^2, no floor) bilinearly at world points (..., 2), and whether
        each lies inside the search space (outside, the value is the nearest edge's)."""
        d = np.asarray(xy, np.float64) - self.prior_pose[:2]
        j0, fx, in_x = _interp_regular(self.grid_x, d[..., 0])
        i0, fy, in_y = _interp_regular(self.grid_y, d[..., 1])
        # Bilinear on log-densities; -inf cells (an empty surface) are clamped for the blend.
        lsf = np.maximum(self.log_surface, -1e4)
        val = (
            (1 - fx) * (1 - fy) * lsf[i0, j0]
            + fx * (1 - fy) * lsf[i0, j0 + 1]
            + (1 - fx) * fy * lsf[i0 + 1, j0]
            + fx * fy * lsf[i0 + 1, j0 + 1]
        )
        return val, in_x & in_y

    def log_likelihood_xy(self, xy: np.ndarray) -> np.ndarray:
        """log p(x, y) per m^2 for world points (N, 2): bilinear on the log-surface, mixed
        with a uniform floor over the search space; outside it, the floor alone."""
        val, inside = self.log_surface_at(xy)
        log_floor = np.log(self.floor / self.search_area)
        mixed = np.logaddexp(np.log1p(-self.floor) + val, log_floor)
        return np.where(inside, mixed, log_floor)

    def log_likelihood_theta(self, theta: np.ndarray) -> np.ndarray:
        """log p(theta) per radian: rotation probabilities interpolated over the heading
        grid (as densities), mixed with a uniform floor over the heading span."""
        theta = np.asarray(theta, np.float64)
        centre = self.headings[self.headings.size // 2]
        rel = wrap_angle(theta - centre) + centre  # unwrap next to the grid
        dens = np.maximum(self.rotation_probs, 1e-300) / self.heading_step
        log_floor = np.log(self.floor / self.heading_span)
        if self.headings.size == 1:
            return np.full(theta.shape, np.log1p(-self.floor) + np.log(dens[0]))
        k0, f, inside = _interp_regular(self.headings, rel)
        val = (1 - f) * np.log(dens[k0]) + f * np.log(dens[k0 + 1])
        return np.where(inside, np.logaddexp(np.log1p(-self.floor) + val, log_floor), log_floor)

    @property
    def log_floor(self) -> float:
        """log of the floor alone (per m^2 and per radian): what a pose the measurement cannot
        place (outside the search space, non-finite) gets."""
        return float(np.log(self.floor / self.search_area) + np.log(self.floor / self.heading_span))

    def log_likelihood(self, poses: np.ndarray) -> np.ndarray:
        """log p(x, y) + log p(theta) for poses (..., 3) (per m^2 and per radian); vectorised.
        A pose with NaN or inf in any component gets ``log_floor``, never NaN, and never the
        score of the angle a huge heading wraps to. ShapeError unless the last axis is 3."""
        try:
            arr = np.asarray(poses, np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"poses: expected numbers of shape (..., 3) = (x, y, theta), got {exc}") from exc
        p = as_poses(arr, "poses").reshape(-1, 3)
        finite = np.isfinite(p).all(axis=1)
        safe = np.where(finite[:, None], p, self.prior_pose[None, :])
        out = self.log_likelihood_xy(safe[:, :2]) + self.log_likelihood_theta(safe[:, 2])
        return np.where(finite, out, self.log_floor).reshape(arr.shape[:-1])

    # -- point estimates -----------------------------------------------------------------
    def _refined_peak(self, i: int, j: int, log_values: np.ndarray | None = None) -> np.ndarray:
        """Offset (m) of the peak at cell (row i, column j) of ``log_values`` (default the
        log-surface), refined by parabolas."""
        values = self.log_surface if log_values is None else log_values
        dj = _parabolic_peak(values[i, :], j)
        di = _parabolic_peak(values[:, j], i)
        sx, sy = self.grid_x[1] - self.grid_x[0], self.grid_y[1] - self.grid_y[0]
        return np.array([self.grid_x[j] + dj * sx, self.grid_y[i] + di * sy])

    @property
    def offset(self) -> np.ndarray:
        """The mode of the surface (m, east/north), refined to sub-cell by parabolas."""
        i, j = np.unravel_index(int(np.argmax(self.log_surface)), self.log_surface.shape)
        return self._refined_peak(int(i), int(j))

    def log_box_prior(self, max_offset_m: float, sigma_m: float = 0.0) -> np.ndarray:
        """log prior (Sy, Sx) of the surface's cells, up to a constant: the offset d uniform on
        the box |d_x|, |d_y| <= ``max_offset_m`` (m) blurred by an isotropic Gaussian of
        ``sigma_m`` (m; the map's registration error and the like, which can put the truth seen
        in the map just outside the box). ``sigma_m`` 0: the hard box, -inf outside it."""
        if not (max_offset_m >= 0 and sigma_m >= 0 and np.isfinite(max_offset_m) and np.isfinite(sigma_m)):
            raise ShapeError(f"box prior: need finite max_offset_m, sigma_m >= 0, got {max_offset_m}, {sigma_m}")

        def axis(d: np.ndarray) -> np.ndarray:
            if sigma_m == 0.0:
                return np.where(np.abs(d) <= max_offset_m, 0.0, -np.inf)
            mass = ndtr((max_offset_m - d) / sigma_m) - ndtr((-max_offset_m - d) / sigma_m)
            return np.log(np.maximum(mass, 1e-300))

        return axis(self.grid_y)[:, None] + axis(self.grid_x)[None, :]

    def offset_within(self, max_offset_m: float, sigma_m: float = 0.0) -> np.ndarray:
        """The posterior mode (m, east/north) of the offset under ``log_box_prior(max_offset_m,
        sigma_m)``: the argmax of surface times prior, refined by parabolas. A box that holds no
        cell centre (hard prior) gives the cell nearest the prior."""
        post = self.log_surface + self.log_box_prior(max_offset_m, sigma_m)
        if not np.isfinite(post).any():
            j, i = np.argmin(np.abs(self.grid_x)), np.argmin(np.abs(self.grid_y))
            return np.array([self.grid_x[j], self.grid_y[i]])
        i, j = np.unravel_index(int(np.argmax(post)), post.shape)
        return self._refined_peak(int(i), int(j), post)

    def pose_within(self, max_offset_m: float, sigma_m: float = 0.0) -> np.ndarray:
        """The pose (x, y, theta) (world frame) of ``offset_within``; the heading is ``heading``
        (the heading grid spans the heading prior's support already)."""
        d = self.offset_within(max_offset_m, sigma_m)
        return np.array([self.prior_pose[0] + d[0], self.prior_pose[1] + d[1], self.heading])

    @property
    def offset_expectation(self) -> np.ndarray:
        """Soft-argmax E[d] (m): pulled toward the prior when the surface is flat."""
        p = self.surface * self.cell_area
        return np.array([(p.sum(0) * self.grid_x).sum(), (p.sum(1) * self.grid_y).sum()])

    @property
    def heading(self) -> float:
        """The heading (rad) of the largest rotation probability, refined by a parabola."""
        k = int(np.argmax(self.rotation_probs))
        dk = _parabolic_peak(np.log(np.maximum(self.rotation_probs, 1e-300)), k)
        return float(wrap_angle(self.headings[k] + dk * self.heading_step))

    @property
    def pose(self) -> np.ndarray:
        """The mode (x, y, theta) in the world frame."""
        d = self.offset
        return np.array([self.prior_pose[0] + d[0], self.prior_pose[1] + d[1], self.heading])

    def covariance(self, window_m: float = 10.0) -> np.ndarray:
        """3 x 3 covariance in the world frame (east, north, theta) around the mode.

        Second moments of the surface within ``window_m`` of the mode (the local peak's
        spread; multimodality shows in ``quality``), at least a cell's variance; heading
        variance from the rotation probabilities around their mode. Position and heading
        are treated as uncorrelated.
        """
        mode = self.offset
        gx, gy = np.meshgrid(self.grid_x, self.grid_y)
        near = (np.abs(gx - mode[0]) <= window_m) & (np.abs(gy - mode[1]) <= window_m)
        w = np.where(near, self.surface, 0.0)
        w = w / max(w.sum(), 1e-300)
        dx, dy = gx - mode[0], gy - mode[1]
        cxx, cyy, cxy = (w * dx * dx).sum(), (w * dy * dy).sum(), (w * dx * dy).sum()
        min_var = self.cell_area / 12.0
        vth = self.heading_variance()
        return np.array([[cxx + min_var, cxy, 0.0], [cxy, cyy + min_var, 0.0], [0.0, 0.0, vth]])

    def position_modes(
        self, max_modes: int = 4, separation_m: float = 8.0, window_m: float = 10.0, min_weight: float = 0.02
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The surface as a few Gaussian peaks: ``weights`` (K,), world ``means`` (K, 2) and
        ``covariances`` (K, 2, 2) (m, m^2), strongest first; the first is the global mode.

        Peaks are local maxima at least ``separation_m`` apart; each cell within ``window_m``
        of a peak belongs to its nearest one, whose weight is that probability mass and whose
        covariance its second moments about the peak (at least a cell's variance). Peaks with
        less than ``min_weight`` of the mass are dropped (never the first). The mass left over
        (1 - sum of weights) is what the surface puts elsewhere."""
        from scipy.ndimage import maximum_filter

        ls = np.where(np.isfinite(self.log_surface), self.log_surface, -1e300)
        sx = abs(float(self.grid_x[1] - self.grid_x[0]))
        size = 2 * max(1, int(np.ceil(separation_m / (2.0 * sx)))) + 1
        is_peak = ls >= maximum_filter(ls, size=size, mode="constant", cval=-np.inf)
        rows, cols = np.nonzero(is_peak & np.isfinite(self.log_surface))
        order = np.argsort(-ls[rows, cols], kind="stable")[:max_modes]
        if order.size == 0:
            raise ShapeError("Measurement.position_modes: the surface has no finite cell")
        peaks = np.array([self._refined_peak(int(rows[k]), int(cols[k])) for k in order])
        gx, gy = np.meshgrid(self.grid_x, self.grid_y)
        dist = np.hypot(gx[None] - peaks[:, 0, None, None], gy[None] - peaks[:, 1, None, None])
        owner = np.where(dist.min(0) <= window_m, dist.argmin(0), -1)
        mass = self.surface * self.cell_area
        min_var = self.cell_area / 12.0
        weights, covs = [], []
        for k, (mx, my) in enumerate(peaks):
            w = np.where(owner == k, mass, 0.0)
            total = float(w.sum())
            dx, dy = gx - mx, gy - my
            m2 = w / max(total, 1e-300)
            cxy = (m2 * dx * dy).sum()
            weights.append(total)
            covs.append(np.array([[(m2 * dx * dx).sum(), cxy], [cxy, (m2 * dy * dy).sum()]]) + min_var * np.eye(2))
        keep = [k for k, w in enumerate(weights) if k == 0 or w >= min_weight]
        means = peaks[keep] + self.prior_pose[None, :2]
        return np.array(weights)[keep], means, np.array(covs)[keep]

    def heading_variance(self) -> float:
        """Variance (rad^2) of the rotation probabilities about their mode (at least a bin's)."""
        dth = wrap_angle(self.headings - self.heading)
        return max(float((self.rotation_probs * dth**2).sum()), self.heading_step**2 / 12.0)

    def quality(self, radius_m: float = 3.0) -> float:
        """Confidence in [0, 1]: the probability mass within ``radius_m`` of the mode.

        Near 1 for a single sharp peak; small for a flat or multimodal surface."""
        mode = self.offset
        gx, gy = np.meshgrid(self.grid_x, self.grid_y)
        near = np.hypot(gx - mode[0], gy - mode[1]) <= radius_m
        return float((self.surface * self.cell_area)[near].sum())

    def peak_to_sidelobe(self, exclude_m: float = 5.0) -> float:
        """(peak - mean) / std of the log-surface outside ``exclude_m`` of the mode."""
        mode = self.offset
        gx, gy = np.meshgrid(self.grid_x, self.grid_y)
        side = self.log_surface[np.hypot(gx - mode[0], gy - mode[1]) > exclude_m]
        side = side[np.isfinite(side)]
        if side.size < 2:
            return float("inf")
        return float((self.log_surface.max() - side.mean()) / max(side.std(), 1e-12))

    def summary(self, max_modes: int = 4, separation_m: float = 8.0) -> MeasurementSummary:
        """What the smoother and the map alignment read of this measurement, without its
        surface (about 1 KB instead of the surface's 130 KB): a long drive keeps one per frame."""
        try:
            modes = self.position_modes(max_modes=max_modes, separation_m=separation_m)
        except ShapeError:  # no finite cell: the smoother skips it as non-finite anyway
            modes = None
        return MeasurementSummary(
            pose=self.pose,
            position_covariance=self.covariance(),
            quality_value=self.quality(),
            floor=self.floor,
            search_area=self.search_area,
            heading=self.heading,
            heading_span=self.heading_span,
            heading_var=self.heading_variance(),
            modes=modes,
            modes_args=(max_modes, separation_m),
        )


@dataclass(frozen=True)
class MeasurementSummary:
    """A measurement reduced to what ``rslpf.estimators.smoother`` and the map alignment use:
    the mode ``pose`` (3,) and its ``covariance()`` (world frame, m and rad), ``quality()``,
    the floor, the search space's area (m^2) and heading span (rad), the heading variance
    (rad^2) and the position peaks of ``position_modes`` for the (max_modes, separation_m) it
    was made with (``Measurement.summary``). Every value is the full measurement's, exactly."""

    pose: np.ndarray
    position_covariance: np.ndarray
    quality_value: float
    floor: float
    search_area: float
    heading: float
    heading_span: float
    heading_var: float
    modes: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    modes_args: tuple[int, float]

    def covariance(self) -> np.ndarray:
        return self.position_covariance.copy()

    def quality(self) -> float:
        return self.quality_value

    def heading_variance(self) -> float:
        return self.heading_var

    def position_modes(
        self, max_modes: int = 4, separation_m: float = 8.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The peaks it was made with; ShapeError for other arguments (the surface is gone)."""
        if (max_modes, separation_m) != self.modes_args:
            raise ShapeError(
                f"MeasurementSummary: made with position_modes(max_modes, separation_m) = {self.modes_args}, "
                f"asked for ({max_modes}, {separation_m}); summarise with the smoother's settings"
            )
        if self.modes is None:
            raise ShapeError("MeasurementSummary.position_modes: the surface had no finite cell")
        return tuple(a.copy() for a in self.modes)  # type: ignore[return-value]
