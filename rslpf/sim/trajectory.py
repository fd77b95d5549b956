"""A vehicle's continuous-time trajectory along a route's lane centre.

The lane centre is the route's centreline offset to the LEFT of the direction of travel (UK)
by a fraction of the road's width, with every corner replaced by a circular arc (junction
turns at a kerb-like radius, bends of a road as wide as the polyline allows). Along it a speed
profile respects the speed limits, a lateral acceleration limit on curvature, acceleration
and braking limits and occasional stops at junctions. Poses are evaluated at any times,
vectorised, so a radar can be cast from each azimuth's own pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from .route import Route
from .types import RoadGraph

__all__ = ["PathConfig", "SpeedConfig", "LanePath", "Trajectory", "lane_path", "plan_speed"]


@dataclass(frozen=True)
class PathConfig:
    """Lane-centre geometry. Radii in metres, as multiples of the road width where noted."""

    lane_offset: float = 0.25  # lane centre left of the centreline, fraction of the width
    left_turn_radius: float = 0.8  # x road width (the inside turn when driving on the left)
    right_turn_radius: float = 1.6  # x road width (across the oncoming lane)
    min_turn_radius: float = 4.0
    max_turn_radius: float = 25.0
    bend_radius: float = 5000.0  # wanted at road bends; limited by the polyline's segments
    road_margin: float = 0.3  # the lane centre stays this far inside the road's edge at turns
    merge_corners: bool = True  # clean tight corners of the offset polyline (slower)
    junction_turn_deg: float = 25.0  # a junction turning more than this takes a turn radius
    min_segment: float = 1.0  # shorter centreline segments are merged into their neighbours
    ds: float = 0.25  # sampling step along the path (m)


@dataclass(frozen=True)
class SpeedConfig:
    """Speed profile limits (m/s, m/s^2, s)."""

    accel: float = 1.0
    decel: float = 1.6
    lateral_accel: float = 2.0
    limit_fraction: tuple[float, float] = (0.82, 1.0)  # of the speed limit, drifting slowly
    fraction_length_m: float = 250.0  # correlation length of that drift
    stop_probability: float = 0.15  # per junction of degree >= 3 (urban)
    stop_duration_s: tuple[float, float] = (2.0, 12.0)
    stop_before_m: float = 6.0  # stop line before the junction's turn
    from_rest: bool = True  # start (and end) standing; else already at speed


@dataclass(frozen=True)
class LanePath:
    """The lane centre sampled every ``ds`` metres: ``xy`` (M, 2), unwrapped heading
    ``theta`` (M,) rad, signed ``curvature`` (M,) 1/m (positive turning left), the
    ``speed_limit`` (M,) m/s, and the arc length (m) at which each junction's turn begins
    (``junction_s``) with that junction's degree in the graph."""

    ds: float
    xy: np.ndarray
    theta: np.ndarray
    curvature: np.ndarray
    speed_limit: np.ndarray
    junction_s: np.ndarray
    junction_degree: np.ndarray
    closed: bool

    @property
    def length(self) -> float:
        return float((len(self.theta) - 1) * self.ds)

    def pose_at(self, s: np.ndarray) -> np.ndarray:
        """Poses (..., 3) at arc lengths ``s`` (m, clipped to the path), theta wrapped."""
        s = np.asarray(s, dtype=np.float64)
        grid = np.arange(len(self.theta)) * self.ds
        x = np.interp(s, grid, self.xy[:, 0])
        y = np.interp(s, grid, self.xy[:, 1])
        th = np.interp(s, grid, self.theta)
        return np.stack([x, y, wrap_angle(th)], -1)

    def section(self, start: float, stop: float) -> LanePath:
        """The open stretch [start, stop] m of this path; a closed path is read cyclically,
        so a section of full length rotates the loop to begin at ``start``."""
        n = len(self.theta)
        i0 = int(round(start / self.ds))
        count = int(np.ceil((stop - start) / self.ds - 1e-6)) + 1  # at least stop - start
        if self.closed:
            period = n - 1  # the last sample repeats the first
            idx = (i0 + np.arange(count)) % period
            turns = (i0 + np.arange(count)) // period
            lap = self.theta[-1] - self.theta[0]
            theta = self.theta[idx] + turns * lap
            js = np.mod(self.junction_s - i0 * self.ds, period * self.ds)
            closed = count - 1 == period
        else:
            idx = np.clip(i0 + np.arange(count), 0, n - 1)
            theta = self.theta[idx]
            js = self.junction_s - i0 * self.ds
            closed = False
        keep = (js >= 0) & (js <= (count - 1) * self.ds)
        return LanePath(
            self.ds,
            self.xy[idx],
            theta,
            self.curvature[idx],
            self.speed_limit[idx],
            js[keep],
            self.junction_degree[keep],
            closed,
        )


def _offset_vertices(p: np.ndarray, off: np.ndarray, closed: bool) -> np.ndarray:
    """Vertices of the polyline ``p`` (M, 2) moved left by the offsets ``off`` of its
    segments. At a clear corner (over 20 degrees) the vertex is the intersection of the two
    offset segments' lines; where the polyline runs nearly straight on it moves along the
    miter by the mean of the two offsets, so a change of offset tapers instead of kinking."""
    seg = (np.roll(p, -1, 0) - p) if closed else np.diff(p, axis=0)
    d = seg / np.hypot(*seg.T)[:, None]
    n = np.stack([-d[:, 1], d[:, 0]], 1)
    if closed:
        da, db, na, nb, oa, ob = np.roll(d, 1, 0), d, np.roll(n, 1, 0), n, np.roll(off, 1), off
        base = p
    else:
        da, db, na, nb, oa, ob = d[:-1], d[1:], n[:-1], n[1:], off[:-1], off[1:]
        base = p[1:-1]
    # mean offset along the miter (na + nb) / (1 + na . nb), of length 1 / cos(turn / 2).
    denom = np.maximum(1.0 + (na * nb).sum(1), 2.0 / 9.0)
    mean = base + (0.5 * (oa + ob))[:, None] * (na + nb) / denom[:, None]
    # exact intersection of the offset lines base + oa na + t da and base + ob nb + u db.
    cross = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    corner = np.abs(cross) > np.sin(np.radians(20.0))
    c = ob[:, None] * nb - oa[:, None] * na
    t = (c[:, 0] * db[:, 1] - c[:, 1] * db[:, 0]) / np.where(corner, cross, 1.0)
    exact = base + oa[:, None] * na + t[:, None] * da
    q = np.where(corner[:, None], exact, mean)
    if closed:
        return q
    return np.concatenate([p[:1] + off[0] * n[:1], q, p[-1:] + off[-1] * n[-1:]], 0)


def _corners(
    q: np.ndarray, widths: np.ndarray, offsets: np.ndarray, at_node: np.ndarray, closed: bool, config: PathConfig
) -> tuple[np.ndarray, ...]:
    """Segment lengths and headings of the offset polyline ``q``, the turn at each vertex
    (between segment j-1 and j; vertex 0 only counts when closed), the wanted arc radius
    and its tangent length."""
    seg = (np.roll(q, -1, 0) - q) if closed else np.diff(q, axis=0)
    seg_len = np.hypot(*seg.T)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    turn = wrap_angle(heading - np.roll(heading, 1))
    prev_width = np.roll(widths, 1)
    width_at = np.maximum(widths, prev_width)  # the turning radius grows with the wider road
    radius = np.where(turn > 0, config.left_turn_radius, config.right_turn_radius) * width_at
    radius = np.clip(radius, config.min_turn_radius, config.max_turn_radius)
    # a kerb-like radius only where a junction turns; straight on through one is a bend.
    sharp = at_node[: len(turn)] & (np.abs(turn) > np.radians(config.junction_turn_deg))
    radius = np.where(sharp, radius, config.bend_radius)
    half = np.abs(turn) / 2
    # keep the arc on the road: its midpoint lies o + r (1 - cos(half)) from each road's
    # centreline on the inside of a left turn, |o - r (1 - cos(half))| on a right turn, and
    # the halves of the arc are no further from their own road than that.
    left = turn > 0
    slack = np.inf
    for w, o in ((widths, offsets), (prev_width, np.roll(offsets, 1))):
        room = w / 2 - config.road_margin
        slack = np.minimum(slack, np.where(left, room - o, room + o))
    radius = np.minimum(radius, np.maximum(slack, 0.05) / np.maximum(1 - np.cos(half), 1e-12))
    want = np.where(half > 1e-7, radius * np.tan(half), 0.0)
    if not closed:
        want[0] = 0.0
    return seg_len, heading, turn, want


def _line_meet(q: np.ndarray, a: int, b: int) -> np.ndarray | None:
    """Where the line of the segment into vertex a meets the line of the segment out of
    vertex b (closed indexing), if in front of both; else None."""
    m = len(q)
    p1, d1 = q[a - 1], q[a] - q[a - 1]
    p2, d2 = q[b], q[(b + 1) % m] - q[b]
    cross = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(cross) < 1e-9:
        return None
    t = ((p2 - p1)[0] * d2[1] - (p2 - p1)[1] * d2[0]) / cross
    merged = p1 + t * d1
    if t <= 0 or (q[(b + 1) % m] - merged) @ d2 <= 0:
        return None
    return merged


def _merge_tight_corners(
    q: np.ndarray,
    p: np.ndarray,
    at_node: np.ndarray,
    seg_arrays: list[np.ndarray],
    closed: bool,
    config: PathConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """Clean the offset polyline ``q``: a segment that the offsets turned backwards (a lane
    offset larger than a short neighbouring segment) and a corner where no arc of
    ``min_turn_radius`` fits beside a short neighbouring segment (a road meeting a
    roundabout's short chords, say) are merged with the vertex across that segment: both
    become the intersection of the outer segments' lines, so one wider arc spans them.
    ``seg_arrays[3:5]`` hold each segment's original direction."""
    tight_deg = np.radians(3.0)
    stuck = np.zeros(len(q), bool)
    for _ in range(4 * len(q)):
        m = len(q)
        if m < 4:
            break
        seg = (np.roll(q, -1, 0) - q) if closed else np.diff(q, axis=0)
        backwards = seg[:, 0] * seg_arrays[3] + seg[:, 1] * seg_arrays[4] <= 1e-6
        if not closed:
            backwards[[0, -1]] = False
        if backwards.any():
            a = int(np.flatnonzero(backwards)[0])
            merged = _line_meet(q, a, (a + 1) % m)
            if merged is None:
                merged = 0.5 * (q[a] + q[(a + 1) % m])
        else:
            seg_len, _, turn, want = _corners(q, seg_arrays[0], seg_arrays[2], at_node, closed, config)
            prev_len = np.roll(seg_len, 1)
            room = 0.5 * np.minimum(seg_len, prev_len)
            fits = room / np.maximum(np.tan(np.abs(turn) / 2), 1e-12)  # largest arc that fits
            short = (want > room * 1.05) & (fits < config.min_turn_radius)
            short &= (np.abs(turn) > tight_deg) & ~stuck[: len(turn)]
            if not short.any():
                break
            j = int(np.argmax(np.where(short, want - room, -np.inf)))
            a = j if seg_len[j] <= prev_len[j] else j - 1  # merge vertex a with a + 1
            if not closed and (a < 1 or a + 1 > m - 2):
                stuck[j] = True
                continue
            a %= m
            ta, tb = turn[a], turn[(a + 1) % m] if (a + 1) % m < len(turn) else 0.0
            opposite = np.sign(ta) != np.sign(tb) and min(abs(ta), abs(tb)) > tight_deg
            merged = None if opposite or abs(ta + tb) > np.radians(165.0) else _line_meet(q, a, (a + 1) % m)
            if merged is None:
                stuck[j] = True
                continue
        b = (a + 1) % m
        q = q.copy()
        q[a] = merged
        if at_node[b] and not at_node[a]:
            p = p.copy()
            p[a] = p[b]
        at_node = at_node.copy()
        at_node[a] |= at_node[b]
        q, p, at_node, stuck = (np.delete(x, b, 0) for x in (q, p, at_node, stuck))
        seg_arrays = [np.delete(x, a, 0) for x in seg_arrays]  # segment a ran from a to b
        if b == 0:  # keep the closed loop's first vertex first
            q, p, at_node, stuck = (np.roll(x, 1, 0) for x in (q, p, at_node, stuck))
            seg_arrays = [np.roll(x, 1, 0) for x in seg_arrays]
    return q, p, at_node, seg_arrays


def _drop_short_segments(
    p: np.ndarray, seg_edge: np.ndarray, at_node: np.ndarray, min_len: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Drop the end vertex of every segment shorter than ``min_len`` (a snapped junction
    stub; the start vertex for the final segment), handing a dropped junction flag on."""
    step = np.hypot(*np.diff(p, axis=0).T)
    short = step < min_len
    if len(p) < 4 or not short.any():
        return p, seg_edge, at_node
    keep = np.ones(len(p), bool)
    node = at_node.copy()
    ends = np.flatnonzero(short[:-1]) + 1  # end vertex of a short segment, not the last
    keep[ends] = False
    node[ends - 1] |= at_node[ends]
    if short[-1] and keep[-2] and len(p) - 2 > 0:
        keep[-2] = False
        node[-1] |= at_node[-2]
    if keep.sum() < 2:
        return p, seg_edge, at_node
    # the segment starting at each kept vertex survives (it now reaches the next kept one).
    return p[keep], seg_edge[keep[:-1]], node[keep]


def lane_path(
    graph: RoadGraph, route: Route, config: PathConfig = PathConfig(), lane_offsets: np.ndarray | None = None
) -> LanePath:
    """The lane centre of ``route`` with rounded corners, sampled about every ``config.ds`` m.

    ``lane_offsets`` (E,) m: per edge, the lane centre's offset left of the centreline in
    the direction of travel; default ``config.lane_offset`` x the edge's width.
    """
    p, seg_edge, at_node = _drop_short_segments(*route.polyline(graph), config.min_segment)
    closed = route.closed
    if closed:  # the last vertex repeats the first
        p, at_node = p[:-1], at_node[:-1]
    widths = np.asarray(graph.widths, dtype=np.float64)[seg_edge]
    limits = np.asarray(graph.speed_limits, dtype=np.float64)[seg_edge]
    if lane_offsets is None:
        offsets = config.lane_offset * widths
    else:
        offsets = np.asarray(lane_offsets, dtype=np.float64)[seg_edge]
    q = _offset_vertices(p, offsets, closed)
    seg = (np.roll(p, -1, 0) - p) if closed else np.diff(p, axis=0)
    seg = seg / np.hypot(*seg.T)[:, None]
    if config.merge_corners:
        q, p, at_node, (widths, limits, offsets, _, _) = _merge_tight_corners(
            q, p, at_node, [widths, limits, offsets, seg[:, 0], seg[:, 1]], closed, config
        )
    seg_len, heading, turn, want = _corners(q, widths, offsets, at_node, closed, config)
    prev_len = np.roll(seg_len, 1)
    half = np.abs(turn) / 2
    tang = np.minimum(want, 0.5 * np.minimum(seg_len, prev_len))
    radius = np.where(half > 1e-7, tang / np.maximum(np.tan(half), 1e-12), np.inf)
    unwrapped = heading[0] + np.concatenate([[0.0], np.cumsum(turn[1:])])
    # pieces in order: straight j (after vertex j's arc), arc j+1, straight j+1, ...
    n_seg = len(seg_len)
    nxt_tang = np.roll(tang, -1) if closed else np.concatenate([tang[1:], [0.0]])
    straight_len = np.maximum(seg_len - tang - nxt_tang, 0.0)
    straight_start = q[:n_seg] + tang[:, None] * np.stack([np.cos(heading), np.sin(heading)], 1)
    arc_idx = np.arange(1, n_seg + 1) % n_seg if closed else np.arange(1, n_seg)
    # interleave: straight j at piece 2j, the arc after it (vertex arc_idx[j]) at 2j + 1.
    n_arc = len(arc_idx)
    n_piece = n_seg + n_arc
    bent = np.isfinite(radius[arc_idx])
    h_in = unwrapped[:n_arc]
    piece_len, piece_h = np.zeros(n_piece), np.zeros(n_piece)
    piece_k, piece_lim = np.zeros(n_piece), np.zeros(n_piece)
    piece_xy = np.zeros((n_piece, 2))
    piece_len[0::2], piece_h[0::2], piece_lim[0::2] = straight_len, unwrapped, limits
    piece_xy[0::2] = straight_start
    arc_r = np.where(bent, radius[arc_idx], 0.0)
    piece_len[1::2] = arc_r * np.abs(turn[arc_idx])
    piece_h[1::2] = h_in
    piece_k[1::2] = np.where(bent, np.sign(turn[arc_idx]) / np.where(bent, arc_r, 1.0), 0.0)
    piece_lim[1::2] = np.minimum(limits[:n_arc], limits[(np.arange(n_arc) + 1) % n_seg])
    piece_xy[1::2] = q[arc_idx] - tang[arc_idx, None] * np.stack([np.cos(h_in), np.sin(h_in)], 1)
    plen = np.asarray(piece_len)
    pstart = np.concatenate([[0.0], np.cumsum(plen)])
    total = float(pstart[-1])
    # a whole number of steps, so that a closed path's last sample is exactly its first.
    m = max(1, int(round(total / config.ds)))
    ds = total / m
    s = np.arange(m + 1) * ds
    k = np.clip(np.searchsorted(pstart, s, side="right") - 1, 0, len(plen) - 1)
    u = s - pstart[k]
    h0, kap, xy0 = piece_h[k], piece_k[k], piece_xy[k]
    h = h0 + kap * u
    bent = np.abs(kap) > 1e-12
    kk = np.where(bent, kap, 1.0)
    dx = np.where(bent, (np.sin(h) - np.sin(h0)) / kk, u * np.cos(h0))
    dy = np.where(bent, -(np.cos(h) - np.cos(h0)) / kk, u * np.sin(h0))
    xy = xy0 + np.stack([dx, dy], 1)
    # junction turns: where each node vertex's arc begins, along the path.
    arc_start = pstart[1::2][:n_arc]
    is_node = at_node[arc_idx]
    degree = np.bincount(np.asarray(graph.edges, dtype=np.int64).ravel(), minlength=len(graph.nodes))
    node_xy = np.asarray(graph.nodes, dtype=np.float64)
    at = p[arc_idx[is_node]]
    nearest = np.argmin(((node_xy[None] - at[:, None]) ** 2).sum(-1), axis=1) if at.size else []
    junction_s = arc_start[is_node]
    junction_deg = degree[nearest] if at.size else np.zeros(0, np.int64)
    return LanePath(
        ds=ds,
        xy=xy,
        theta=h,
        curvature=kap,
        speed_limit=piece_lim[k],
        junction_s=np.asarray(junction_s, dtype=np.float64),
        junction_degree=np.asarray(junction_deg, dtype=np.int64),
        closed=closed,
    )


def _smooth_noise(n: int, corr: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) smooth zero-mean noise of unit-ish std with correlation length ``corr`` samples."""
    k = max(1, int(corr))
    white = rng.standard_normal(n + 2 * k)
    kernel = np.exp(-0.5 * (np.arange(-2 * k, 2 * k + 1) / k) ** 2)
    out = np.convolve(white, kernel / np.sqrt((kernel**2).sum()), mode="same")[k : k + n]
    return out


def plan_speed(
    path: LanePath, config: SpeedConfig, rng: np.random.Generator, stops: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Speed (M,) m/s at each path sample and dwell time (M,) s spent stopped there.

    The vehicle starts and ends at rest when ``config.from_rest`` (else at speed); stops
    happen before junctions of degree >= 3 with ``config.stop_probability`` when ``stops``.
    """
    n = len(path.theta)
    lo, hi = config.limit_fraction
    drift = _smooth_noise(n, config.fraction_length_m / path.ds, rng)
    frac = lo + (hi - lo) * 0.5 * (1.0 + np.tanh(drift))
    vmax = frac * path.speed_limit
    vmax = np.minimum(vmax, np.sqrt(config.lateral_accel / np.maximum(np.abs(path.curvature), 1e-9)))
    dwell = np.zeros(n)
    if stops and config.stop_probability > 0:
        for s_j, deg in zip(path.junction_s, path.junction_degree, strict=True):
            if deg >= 3 and rng.random() < config.stop_probability:
                i = int(round((s_j - config.stop_before_m) / path.ds))
                if 0 < i < n - 1:
                    vmax[i] = 0.0
                    dwell[i] = rng.uniform(*config.stop_duration_s)
    if config.from_rest:
        vmax[0] = vmax[-1] = 0.0
    v = vmax.copy()
    up = 2.0 * config.accel * path.ds
    down = 2.0 * config.decel * path.ds
    for i in range(1, n):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + up))
    for i in range(n - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + down))
    return v, dwell


@dataclass(frozen=True)
class Trajectory:
    """Arc length along ``path`` as a piecewise-linear function of time: knots ``t_knots``
    (K,) s since the start of the drive and ``s_knots`` (K,) m (a stop is two knots with the
    same arc length)."""

    path: LanePath
    t_knots: np.ndarray
    s_knots: np.ndarray

    @staticmethod
    def from_speed(path: LanePath, speed: np.ndarray, dwell: np.ndarray) -> Trajectory:
        mean_v = np.maximum(0.5 * (speed[1:] + speed[:-1]), 1e-3)
        arrive = np.concatenate([[0.0], np.cumsum(path.ds / mean_v)])
        waited = np.concatenate([[0.0], np.cumsum(dwell)[:-1]])
        t = arrive + waited
        s = np.arange(len(speed)) * path.ds
        stops = np.flatnonzero(dwell > 0)
        t = np.insert(t, stops + 1, t[stops] + dwell[stops])
        s = np.insert(s, stops + 1, s[stops])
        return Trajectory(path, t, s)

    @property
    def duration(self) -> float:
        """Seconds from the start to the end of the drive."""
        return float(self.t_knots[-1])

    def arc_length_at(self, t: np.ndarray) -> np.ndarray:
        """Arc length (m) reached at times ``t`` (s), clamped to [0, duration]."""
        return np.interp(np.asarray(t, dtype=np.float64), self.t_knots, self.s_knots)

    def pose_at(self, t: np.ndarray) -> np.ndarray:
        """World poses (..., 3) at times ``t`` (s since the start)."""
        return self.path.pose_at(self.arc_length_at(t))

    def speed_at(self, t: np.ndarray) -> np.ndarray:
        """Speed (m/s) at times ``t`` (s), from the knot slopes."""
        t = np.asarray(t, dtype=np.float64)
        dt = np.diff(self.t_knots)
        slope = np.where(dt > 0, np.diff(self.s_knots) / np.where(dt > 0, dt, 1.0), 0.0)
        k = np.clip(np.searchsorted(self.t_knots, t, side="right") - 1, 0, len(slope) - 1)
        return slope[k]
