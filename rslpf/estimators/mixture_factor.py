"""A max-mixture measurement factor: an RSL-Net surface as several peaks and a uniform floor.

A Gaussian at the surface's global mode (a ``PriorFactorPose2``) pulls the whole graph to a
wrong peak as hard as to the right one: on a highway the correlation surface often has a
second peak on the other carriageway, as sharp as the true one. Olson and Agarwal's
max-mixture ("Inference on networks of mixtures for robust robot mapping", RSS 2012) keeps
the surface's structure instead: the factor's negative log-likelihood is the smallest over
its components (each peak of ``Measurement.position_modes`` as a Gaussian weighted by its
mass, and the uniform floor of the search area), so at every linearisation the optimiser
follows the peak nearest the current estimate, or none. Heading is a Gaussian about the
rotation mode mixed the same way with a uniform floor over the heading span.

The error is a 5-vector e with 0.5 |e|^2 = -a log p(pose) + const (a: the likelihood
exponent, tempering errors correlated between frames): the whitened position residual of
the chosen component (2; zero for the floor), sqrt(2 (c_k - c_min)) for its normalising
constant c_k (1), then the same for heading (2). Residuals are in the world frame (east,
north, theta); the Jacobian is with respect to GTSAM's Pose2 tangent (forward, left, theta).

``aligned_max_mixture_factor`` evaluates the same error at the pose seen in the map's frame,
o + A (x - o) (``rslpf.estimators.map_alignment``; A a Pose2 variable of the graph, o a fixed pivot), so
the graph estimates the map's georeferencing error along with the poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from ..errors import ShapeError
from ..geometry import wrap_angle
from ..sensor.measurement import Measurement

__all__ = [
    "MixtureComponents",
    "mixture_components",
    "max_mixture_error",
    "max_mixture_factor",
    "aligned_max_mixture_error",
    "aligned_max_mixture_factor",
]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class MixtureComponents:
    """One measurement's mixture, tempered and floored, ready for the factor.

    means (K, 2) world positions (m); chol (K, 2, 2) lower Cholesky factors of the tempered
    covariances; costs (K + 1,) the constants -a log(weight x normaliser) of the K peaks
    and, last, of the uniform floor; heading, heading_sigma (rad) and heading_costs (2,)
    (Gaussian, floor) likewise."""

    means: np.ndarray
    chol: np.ndarray
    costs: np.ndarray
    heading: float
    heading_sigma: float
    heading_costs: np.ndarray

    def __post_init__(self) -> None:
        k = self.means.shape[0]
        if self.means.shape != (k, 2) or self.chol.shape != (k, 2, 2) or self.costs.shape != (k + 1,):
            raise ShapeError(
                f"MixtureComponents: means {self.means.shape}, chol {self.chol.shape} and costs "
                f"{self.costs.shape} do not describe K peaks plus a floor"
            )

    def covariance(self, k: int) -> np.ndarray:
        """Tempered 2 x 2 covariance (m^2) of peak k."""
        return self.chol[k] @ self.chol[k].T


def mixture_components(
    measurement: Measurement,
    exponent: float = 0.5,
    min_sigma_xy: float = 0.3,
    min_sigma_theta: float = float(np.radians(0.3)),
    inflation: float = 1.0,
    max_modes: int = 4,
    separation_m: float = 8.0,
) -> MixtureComponents:
    """The mixture of ``measurement``: its position peaks (covariances plus the floors
    ``min_sigma_*``, times ``inflation``, divided by ``exponent``), its floor weight over the
    search area, and its heading mode."""
    a = float(exponent)
    floor = float(measurement.floor)
    mass, means, covs = measurement.position_modes(max_modes=max_modes, separation_m=separation_m)
    covs = (covs + min_sigma_xy**2 * np.eye(2)) * inflation
    weights = np.maximum((1.0 - floor) * mass, 1e-12)
    floor_weight = floor + (1.0 - floor) * max(0.0, 1.0 - float(mass.sum()))  # the floor and the mass between peaks
    peak_costs = a * (-np.log(weights) + _LOG_2PI + 0.5 * np.log(np.linalg.det(covs)))
    floor_cost = a * (-np.log(floor_weight) + np.log(measurement.search_area))
    var_th = (measurement.heading_variance() + min_sigma_theta**2) * inflation
    heading_costs = a * np.array(
        [
            -np.log1p(-floor) + 0.5 * (_LOG_2PI + np.log(var_th)),
            -np.log(floor) + np.log(measurement.heading_span),
        ]
    )
    return MixtureComponents(
        means=means,
        chol=np.linalg.cholesky(covs / a),
        costs=np.append(peak_costs, floor_cost),
        heading=measurement.heading,
        heading_sigma=float(np.sqrt(var_th / a)),
        heading_costs=heading_costs,
    )


def max_mixture_error(
    pose: np.ndarray, comps: MixtureComponents, jacobian: bool = False
) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int]]:
    """The factor's error (5,) at ``pose`` (x, y, theta) (world frame, m and rad), its 5 x 3
    Jacobian in the Pose2 tangent (if asked) and the chosen (position, heading) components
    (index K / 1: the floor)."""
    x, y, theta = (float(v) for v in pose)
    r = np.array([x, y])[None, :] - comps.means  # (K, 2)
    white = np.linalg.solve(comps.chol, r[..., None])[..., 0]  # L^-1 r, (K, 2)
    totals = np.append(0.5 * (white**2).sum(1), 0.0) + comps.costs
    k = int(np.argmin(totals))
    c_min = float(comps.costs.min())
    rth = float(wrap_angle(theta - comps.heading)) / comps.heading_sigma
    th_totals = np.array([0.5 * rth**2, 0.0]) + comps.heading_costs
    h = int(np.argmin(th_totals))
    h_min = float(comps.heading_costs.min())
    peak = k < comps.means.shape[0]
    error = np.array(
        [
            white[k, 0] if peak else 0.0,
            white[k, 1] if peak else 0.0,
            np.sqrt(2.0 * max(comps.costs[k] - c_min, 0.0)),
            rth if h == 0 else 0.0,
            np.sqrt(2.0 * max(comps.heading_costs[h] - h_min, 0.0)),
        ]
    )
    jac = None
    if jacobian:
        jac = np.zeros((5, 3))
        if peak:
            c, s = np.cos(theta), np.sin(theta)
            rot = np.array([[c, -s], [s, c]])  # d(x, y) / d(forward, left)
            jac[:2, :2] = np.linalg.solve(comps.chol[k], rot)
        if h == 0:
            jac[3, 2] = 1.0 / comps.heading_sigma
    return error, jac, (k, h)


def max_mixture_factor(key: int, comps: MixtureComponents) -> gtsam.CustomFactor:
    """A GTSAM factor on the Pose2 ``key`` with :func:`max_mixture_error` (unit noise)."""

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        p = values.atPose2(this.keys()[0])
        e, jac, _ = max_mixture_error(np.array([p.x(), p.y(), p.theta()]), comps, jacobians is not None)
        if jacobians is not None:
            jacobians[0] = jac
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(5), [key], error)


def aligned_max_mixture_error(
    pose: gtsam.Pose2, alignment: gtsam.Pose2, pivot: np.ndarray, comps: MixtureComponents, jacobian: bool = False
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """:func:`max_mixture_error` at the map-frame pose o + A (x - o) of the world pose ``pose``
    (x) under the alignment ``alignment`` (A) about ``pivot`` (o, (2,) m); Jacobians (5 x 3
    each, Pose2 tangents) with respect to x and A if asked."""
    local = gtsam.Pose2(pose.x() - pivot[0], pose.y() - pivot[1], pose.theta())
    seen = alignment.compose(local)
    error, jac, _ = max_mixture_error(
        np.array([seen.x() + pivot[0], seen.y() + pivot[1], seen.theta()]), comps, jacobian
    )
    if not jacobian:
        return error, None
    # d(A x) / d(A) = Ad(x^-1) and d(A x) / d(x) = I (right perturbations); the pivot shifts
    # positions only, so the tangents at x and at o + A (x - o) are those of local and seen.
    return error, [jac, jac @ local.inverse().AdjointMap()]


def aligned_max_mixture_factor(
    key: int, alignment_key: int, pivot: np.ndarray, comps: MixtureComponents
) -> gtsam.CustomFactor:
    """A GTSAM factor on the Pose2 ``key`` and the map alignment ``alignment_key`` with
    :func:`aligned_max_mixture_error` (unit noise)."""
    pivot = np.asarray(pivot, np.float64)

    def error(this: gtsam.CustomFactor, values: gtsam.Values, jacobians: list | None) -> np.ndarray:
        keys = this.keys()
        e, jac = aligned_max_mixture_error(
            values.atPose2(keys[0]), values.atPose2(keys[1]), pivot, comps, jacobians is not None
        )
        if jacobians is not None:
            jacobians[0], jacobians[1] = jac
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(5), [key, alignment_key], error)
