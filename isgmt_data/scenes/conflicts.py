"""Conflicts between two paths: one distance profile, two summaries.

Two paths conflict where one comes close to the other. Everything here starts from the
same computation, :func:`distance_profile`: the distance of samples of one path to the
other path and the arc length of their nearest points on it, through the one projection
(:func:`~isgmt_data.scenes.geometry.project_to_polylines`). Two users need two
summaries of that profile:

- :func:`find_conflicts` (scenes, hence the simulator): every *zone* where two route
  centre lines come closer than a lane width, sampled every 0.25 m, with its extent on
  both routes, its kind (crossing, merge, diverge, from the headings and from where the
  lines join or split) and who yields. The simulator needs the whole zone to know when
  a vehicle is in it.
- :func:`path_conflicts` (the decision model: the synthetic drivers and the IRL): the
  *first point* where a path comes within ``conflict_dist`` (1.5 m) of another, after a
  shared start (same lane: car following), for thousands of pairs of recorded tracks at
  once on their 2 m resampling (:class:`~isgmt_data.scenes.geometry.PathTable`).

Neither is derived from the other: their thresholds (lane width against 1.5 m), their
sampling (0.25 m against the tables' 2 m) and their inputs (a scene's routes against any
paths, recorded tracks included) differ, and the decision model's conflict point taken
from the scene zones would move the numbers that the synthetic drivers chose from and
that the IRL recomputes. What they share is the profile and the projection beneath it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from isgmt_data.scenes.geometry import PathTable, Polyline, project_to_polylines
from isgmt_data.scenes.scene import Conflict, Route


def distance_profile(
    samples: np.ndarray, vertices: np.ndarray, arcs: np.ndarray, n_vertices: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Distance of the samples of one path to another path, batched over pairs.

    Parameters
    ----------
    samples : ndarray of shape (b, p, 2)
        Points along the first path of each pair [m].
    vertices, arcs, n_vertices
        The other path of each pair, as in
        :func:`~isgmt_data.scenes.geometry.project_to_polylines`.

    Returns
    -------
    dist : ndarray of shape (b, p)
        Distance of each sample to the other path [m].
    foot : ndarray of shape (b, p)
        Arc length of its nearest point on the other path [m].
    """
    foot, offset, _ = project_to_polylines(samples, vertices, arcs, n_vertices)
    return np.abs(offset), foot


def path_conflicts(
    table_a: PathTable,
    ia: np.ndarray,
    table_b: PathTable,
    ib: np.ndarray,
    conflict_dist: float,
    budget: int = 2_000_000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First crossing or merge of path ``a`` with path ``b``, for many pairs at once.

    The conflict point on ``a`` is where ``a`` first comes within ``conflict_dist`` of
    ``b`` (linear interpolation of the distance profile between resampled points), after
    any stretch where the two start together (same lane from the start: car following,
    not a conflict). The point on ``b`` is the projection of that point onto ``b``.

    Parameters
    ----------
    table_a, table_b : PathTable
    ia, ib : ndarray of shape (n_pairs,), int
        Path indices into ``table_a`` and ``table_b``.
    conflict_dist : float
        Two paths conflict where they come closer than this [m]
        (``PartnerConfig.conflict_dist``).
    budget : int
        Pairs are processed in batches of about this many (point, segment) combinations
        (bounds memory).

    Returns
    -------
    has : ndarray of shape (n_pairs,), bool
        The paths conflict.
    s_a, s_b : ndarray of shape (n_pairs,)
        Arc length of the conflict point on ``a`` and on ``b`` [m] (NaN without conflict).
    """
    ia = np.asarray(ia, dtype=np.int64).reshape(-1)
    ib = np.asarray(ib, dtype=np.int64).reshape(-1)
    n = len(ia)
    has = np.zeros(n, dtype=bool)
    s_a = np.full(n, np.nan)
    s_b = np.full(n, np.nan)
    if n == 0:
        return has, s_a, s_b
    thr = conflict_dist
    arcs_a, arcs_b = table_a.arcs(), table_b.arcs()
    npt_a, npt_b = table_a.n_points, table_b.n_points
    m_a = table_a.xy.shape[1]
    chunk = max(1, budget // (m_a * table_b.xy.shape[1]))
    for lo in range(0, n, chunk):
        sl = slice(lo, lo + chunk)
        dist, _ = distance_profile(table_a.xy[ia[sl]], table_b.xy[ib[sl]], arcs_b[ib[sl]], npt_b[ib[sl]])
        real = np.arange(m_a)[None, :] < npt_a[ia[sl]][:, None]
        close = (dist < thr) & real
        # skip the run that starts at the first point (shared start = same lane)
        initial_run = ~np.logical_or.accumulate(~close, axis=1)
        cand = close & ~initial_run
        prev_far = np.concatenate([np.ones((close.shape[0], 1), bool), ~close[:, :-1]], axis=1)
        onset = cand & prev_far
        found = onset.any(axis=1)
        k = np.argmax(onset, axis=1)
        rows = np.nonzero(found)[0]
        if len(rows) == 0:
            continue
        kk = k[rows]
        d1 = dist[rows, kk]
        d0 = dist[rows, kk - 1]
        frac = np.clip((d0 - thr) / np.maximum(d0 - d1, 1e-12), 0.0, 1.0)
        arc = arcs_a[ia[sl]][rows, kk - 1] + frac * (arcs_a[ia[sl]][rows, kk] - arcs_a[ia[sl]][rows, kk - 1])
        glob = np.arange(n)[sl][rows]
        has[glob] = True
        s_a[glob] = arc
    if has.any():
        idx = np.nonzero(has)[0]
        pts = table_a.position(ia[idx], s_a[idx])
        s_b[idx] = table_b.project(ib[idx], pts)[0]
    return has, s_a, s_b


# ---------------------------------------------------------------------------------------
# conflict zones of a scene's routes


#: Sampling step used to find conflict zones [m].
CONFLICT_DS: float = 0.25
#: Two centre lines closer than this are "joined" (same lane) [m].
JOIN_TOL: float = 0.02
#: Offset below which a sample counts as exactly on the other lane, for placing the
#: joining / splitting point [m] (well above the < 1 mm chord error of the arcs).
POINT_TOL: float = 0.003
#: Heading difference above which a conflict is a crossing, not a merge / diverge [rad].
CROSS_ANGLE: float = np.deg2rad(20.0)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges of the True runs of a 1-d boolean mask."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class _Side:
    s: np.ndarray  # sample arc lengths on this route
    d: np.ndarray  # distance of each sample to the other route
    foot: np.ndarray  # arc length of the nearest point on the other route


def _side(p: Polyline, q: Polyline, ds: float) -> _Side:
    """Distance profile of ``p`` (sampled every ``ds`` metres at most) to ``q``.

    ``q`` is resampled every ``ds / 2`` metres (chord error < 1 mm at the radii used).
    """
    s = np.linspace(0.0, p.length, max(int(np.ceil(p.length / ds)), 1) + 1)
    nq = max(int(np.ceil(q.length / (ds / 2))), 1) + 1
    sq = np.linspace(0.0, q.length, nq)
    dist, foot = distance_profile(p.position(s)[None], q.position(sq)[None], sq[None])
    return _Side(s, dist[0], foot[0])


def _pair_conflicts(
    a: Route, b: Route, lane_width: float, ds: float
) -> list[tuple[str, tuple[float, float], tuple[float, float], float, float]]:
    """Conflict zones of one ordered pair: ``(kind, s_a, s_b, point_a, point_b)`` each."""
    # adjacent parallel lanes are exactly one lane width apart: they must not count
    thr = lane_width - 1e-6
    sa, sb = _side(a.path, b.path, ds), _side(b.path, a.path, ds)
    runs_b = _runs(sb.d < thr)
    out = []
    for i0, i1 in _runs(sa.d < thr):
        k = i0 + int(np.argmin(sa.d[i0 : i1 + 1]))
        # the b-run holding the foot of a's closest point is the same zone seen from b
        fb = sa.foot[k]
        cand = [r for r in runs_b if sb.s[r[0]] - ds <= fb <= sb.s[r[1]] + ds]
        if not cand:
            continue
        j0, j1 = cand[0]
        seg_a = (float(sa.s[i0]), float(sa.s[i1]))
        seg_b = (float(sb.s[j0]), float(sb.s[j1]))
        dh = abs(_wrap(a.path.heading(sa.s[k]) - b.path.heading(fb)))
        if dh > CROSS_ANGLE:
            pa = _refine_crossing(a.path, b.path, float(sa.s[k]), fb)
            out.append(("cross", seg_a, seg_b, pa[0], pa[1]))
            continue
        ja = np.flatnonzero(sa.d[i0 : i1 + 1] < JOIN_TOL) + i0
        jb = np.flatnonzero(sb.d[j0 : j1 + 1] < JOIN_TOL) + j0
        if len(ja) == 0 or len(jb) == 0:
            # close and parallel but never in the same lane: a near miss of two lanes
            out.append(("cross", seg_a, seg_b, float(sa.s[k]), float(fb)))
            continue
        # the joining / splitting point: where the offset falls below POINT_TOL (tangent
        # arcs leave a lane quadratically, so JOIN_TOL alone would place it ~0.5 m early)
        # on b, take the feet of a's points, so both name the same place on the ground
        (join_a, split_a), (join_b, split_b) = _ends(sa, ja, i0, i1)
        joins = ja[0] > i0 or jb[0] > j0  # apart before the shared stretch
        splits = ja[-1] < i1 or jb[-1] < j1  # apart after it
        if joins and splits:
            mid_a, mid_b = 0.5 * (join_a + split_a), 0.5 * (join_b + split_b)
            out.append(("merge", (seg_a[0], mid_a), (seg_b[0], mid_b), join_a, join_b))
            out.append(("diverge", (mid_a, seg_a[1]), (mid_b, seg_b[1]), split_a, split_b))
        elif joins:
            out.append(("merge", seg_a, seg_b, join_a, join_b))
        elif splits:
            out.append(("diverge", seg_a, seg_b, split_a, split_b))
        # neither: the same lane throughout, i.e. a duplicate route: nothing to resolve
    return out


def _ends(side: _Side, joined: np.ndarray, lo: int, hi: int):
    """(first, last) arc length of the shared stretch on this route and their feet on the other."""
    tight = np.flatnonzero(side.d[lo : hi + 1] < POINT_TOL) + lo
    idx = tight if len(tight) else joined
    k0, k1 = idx[0], idx[-1]
    return (float(side.s[k0]), float(side.s[k1])), (float(side.foot[k0]), float(side.foot[k1]))


def _refine_crossing(p: Polyline, q: Polyline, sp: float, sq: float) -> tuple[float, float]:
    """Arc lengths of the exact closest approach near (sp, sq): a few alternating projections."""
    for _ in range(4):
        sq = float(q.project(p.position(sp))[0])
        sp = float(p.project(q.position(sq))[0])
    return sp, sq


def find_conflicts(
    routes: Mapping[str, Route],
    lane_width: float,
    yielder=None,
    ds: float = CONFLICT_DS,
) -> tuple[Conflict, ...]:
    """Every conflict zone between pairs of routes, computed from their centre lines.

    Parameters
    ----------
    routes : mapping of str to Route
    lane_width : float
        Two centre lines closer than this [m] conflict.
    yielder : callable, optional
        ``yielder(kind, route_a, route_b, point_a, point_b) -> str | None`` deciding who
        gives way; default :func:`default_yielder`.
    ds : float
        Sampling step along each route [m].

    Returns
    -------
    tuple of Conflict
        Each unordered pair once (``route_a < route_b``), ordered by route names then
        ``point_a``.
    """
    yielder = yielder or default_yielder
    names = sorted(routes)
    out: list[Conflict] = []
    for i, na in enumerate(names):
        for nb in names[i + 1 :]:
            a, b = routes[na], routes[nb]
            for kind, s_a, s_b, pa, pb in _pair_conflicts(a, b, lane_width, ds):
                out.append(Conflict(na, nb, kind, s_a, s_b, pa, pb, yielder(kind, a, b, pa, pb)))
    return tuple(out)


def default_yielder(kind: str, a: Route, b: Route, point_a: float, point_b: float) -> str | None:
    """Right of way at an intersection: the main road first, then straight before turning.

    A diverge needs no yielding. Otherwise a non-priority route yields to a priority one;
    between equal ranks a left turn yields to oncoming traffic (straight or right).
    """
    if kind == "diverge":
        return None
    if a.priority != b.priority:
        return b.name if a.priority else a.name
    rank = {"straight": 0, "right": 1, "left": 2, "ring": 3}
    if rank[a.turn] == rank[b.turn]:
        return None
    return a.name if rank[a.turn] > rank[b.turn] else b.name


__all__ = [
    "CONFLICT_DS",
    "CROSS_ANGLE",
    "JOIN_TOL",
    "POINT_TOL",
    "default_yielder",
    "distance_profile",
    "find_conflicts",
    "path_conflicts",
]
