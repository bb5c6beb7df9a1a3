"""Scenario layouts: a scene's routes and conflicts compiled into lookup arrays.

The geometry is the scene module's (``isgmt_data.scenes``), never redrawn here. A
:class:`Layout` turns it into small tables indexed by route (``R`` routes), so that the
step function resolves "who follows whom" and "who yields to whom" for every pair of
vehicles of every world with array gathers:

- shared lane segments of each ordered route pair (leaders across merges and diverges);
- conflict zones (crossings and merges) with the right of way;
- spawn entries and the routes that start there.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from isgmt_data.behaviour import RewardParams
from isgmt_data.errors import InputError
from isgmt_data.scenes.geometry import PathTable
from isgmt_data.shapes import T_INTERSECTION
from isgmt_train.sim import _kernels
from isgmt_train.sim.config import normalise_scenario

#: Most shared segments / conflict zones one ordered route pair can have.
MAX_SHARED = 2
MAX_CONFLICTS = 2
#: Grid step of the path lookup table [m].
TABLE_DS = 0.25


class KernelTables(NamedTuple):
    """A layout's tables grouped as the compiled kernels take them (plain tuples each).

    The layout of every tuple is documented once, in :mod:`isgmt_train.sim._kernels`.
    """

    path: tuple
    routes: tuple
    lanes: tuple
    zones: tuple
    entries: tuple


@dataclass(frozen=True)
class Layout:
    """A scene compiled for the simulator (all arrays read-only by convention).

    Attributes
    ----------
    scene : object
        The ``isgmt_data.scenes.Scene`` it came from.
    names : list of str
        Route names; route index ``r`` is ``names[r]``.
    table : PathTable
        Positions / headings by (route index, arc length).
    lengths : ndarray of shape (R,)
        Route lengths [m].
    v_desired : ndarray of shape (R,)
        Free speed of each route [m/s].
    ego_route : int
        Route index of the ego.
    social_routes : ndarray of shape (n_social_routes,)
        Route indices social vehicles use.
    entry_routes : ndarray of shape (E, max_routes_per_entry)
        Social route indices per spawn entry, padded with -1.
    entry_count : ndarray of shape (E,)
        Number of routes per entry.
    entry_xy : ndarray of shape (E, 2)
        Start point of each entry [m].
    share_ok : ndarray of shape (R, R, MAX_SHARED), bool
        Whether the ordered pair (a, b) has shared segment k.
    share_a0, share_a1, share_b0, share_b1 : ndarray of shape (R, R, MAX_SHARED)
        Arc lengths [m] where the shared lane starts / ends on a and on b.
    conf_ok : ndarray of shape (R, R, MAX_CONFLICTS), bool
        Whether the ordered pair has conflict zone k (crossing or merge).
    conf_alo, conf_ahi, conf_blo, conf_bhi : ndarray of shape (R, R, MAX_CONFLICTS)
        Zone interval [m] on a and on b (a merge zone ends at the joining point).
    conf_a_yields : ndarray of shape (R, R, MAX_CONFLICTS), bool
        Whether a vehicle on a gives way to one on b in that zone.
    zone_lo, zone_hi : ndarray of shape (R, MAX_ZONES)
        The conflict zones of each route (union over partners), padded with NaN [m];
        used by the deadlock rule.
    v_ref : float
        Reference speed of the behaviour model [m/s].
    lane_width : float
        [m].
    """

    scene: object
    names: list[str]
    table: PathTable
    lengths: np.ndarray
    v_desired: np.ndarray
    ego_route: int
    social_routes: np.ndarray
    entry_routes: np.ndarray
    entry_count: np.ndarray
    entry_xy: np.ndarray
    share_ok: np.ndarray
    share_a0: np.ndarray
    share_a1: np.ndarray
    share_b0: np.ndarray
    share_b1: np.ndarray
    conf_ok: np.ndarray
    conf_alo: np.ndarray
    conf_ahi: np.ndarray
    conf_blo: np.ndarray
    conf_bhi: np.ndarray
    conf_a_yields: np.ndarray
    zone_lo: np.ndarray
    zone_hi: np.ndarray
    v_ref: float
    lane_width: float

    @property
    def n_routes(self) -> int:
        """Number of routes R."""
        return len(self.names)

    @functools.cached_property
    def flat(self) -> dict[str, np.ndarray]:
        """1-d lookup tables by ordered route pair ``a·R + b`` (fast ``take`` gathers).

        Keys ``share_{a0,a1,b0,b1}_{k}`` and ``conf_{alo,ahi,blo,bhi,yields}_{k}`` per
        segment / zone ``k``; ``n_share`` and ``n_conf`` (counts per pair).
        """
        R = self.n_routes
        out: dict[str, np.ndarray] = {}
        for k in range(MAX_SHARED):
            for c in ("a0", "a1", "b0", "b1"):
                out[f"share_{c}_{k}"] = np.ascontiguousarray(getattr(self, f"share_{c}")[:, :, k].reshape(R * R))
        for k in range(MAX_CONFLICTS):
            for c in ("alo", "ahi", "blo", "bhi"):
                out[f"conf_{c}_{k}"] = np.ascontiguousarray(getattr(self, f"conf_{c}")[:, :, k].reshape(R * R))
            out[f"conf_yields_{k}"] = self.conf_a_yields[:, :, k].reshape(R * R).copy()
        # pair arithmetic runs in float32 (half the memory traffic; mm resolution at 150 m)
        out = {k: (v.astype(np.float32) if v.dtype == np.float64 else v) for k, v in out.items()}
        out["n_share"] = self.share_ok.sum(axis=2).reshape(R * R)
        out["n_conf"] = self.conf_ok.sum(axis=2).reshape(R * R)
        with np.errstate(invalid="ignore"):
            has = ~np.all(np.isnan(self.zone_lo), axis=1)
            out["last_zone_lo"] = np.where(has, np.nanmax(np.where(has[:, None], self.zone_lo, 0.0), axis=1), -np.inf)
            out["last_zone_hi"] = np.where(has, np.nanmax(np.where(has[:, None], self.zone_hi, 0.0), axis=1), -np.inf)
        return out

    @functools.cached_property
    def stacked(self) -> dict[str, np.ndarray]:
        """The route-pair tables of :attr:`flat` arranged for the compiled kernels.

        - ``share``: (MAX_SHARED, R·R, 4) float32, shared segment ``k`` as
          ``(a0, a1, b0, b1)``; ``conf``: (MAX_CONFLICTS, R·R, 4) float32, zone ``k`` as
          ``(alo, ahi, blo, bhi)``; NaN where the pair has no segment / zone ``k`` (every
          comparison with it is False, so the kernels need no count per pair).
        - ``conf_yields``: (MAX_CONFLICTS, R·R) bool.
        - ``share_multi``, ``conf_multi``: (R,) bool, whether a route has a partner with
          more than one segment / zone (only those routes look at ``k >= 1``).
        """
        f, R = self.flat, self.n_routes
        out = {}
        for name, cols, n_max, count in (("share", ("a0", "a1", "b0", "b1"), MAX_SHARED, "n_share"),
                                         ("conf", ("alo", "ahi", "blo", "bhi"), MAX_CONFLICTS, "n_conf")):
            tab = np.stack([np.stack([f[f"{name}_{c}_{k}"] for c in cols], axis=-1) for k in range(n_max)])
            for k in range(n_max):
                tab[k][f[count] <= k] = np.nan
            out[name] = np.ascontiguousarray(tab, dtype=np.float32)
            out[f"{name}_multi"] = (f[count].reshape(R, R) > 1).any(axis=1)
        out["conf_yields"] = np.stack([f[f"conf_yields_{k}"] for k in range(MAX_CONFLICTS)])
        return out

    @functools.cached_property
    def flat_path(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
        """The path table as flat 1-d arrays ``(x, y, yaw, n_grid, ds)``, index ``r·n_grid + i``."""
        t = self.table
        return (np.ascontiguousarray(t.xy[..., 0].ravel()), np.ascontiguousarray(t.xy[..., 1].ravel()),
                np.ascontiguousarray(t.yaw.ravel()), t.xy.shape[1], t.ds)

    @functools.cached_property
    def flat_trig(self) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the path table's headings, flat like :attr:`flat_path`.

        Headings only change where a vehicle moves on the grid, so their trigonometry is
        done once here and gathered per step (``poses_trig``) instead of calling
        ``cos`` / ``sin`` on every vehicle of every world each step.
        """
        yaw = self.flat_path[2]
        return np.cos(yaw), np.sin(yaw)

    @functools.cached_property
    def kernel_tables(self) -> KernelTables:
        """The tables the step kernels read, built once (``path``, ``routes``, ``lanes``,
        ``zones``, ``entries``; see :mod:`isgmt_train.sim._kernels`)."""
        tx, ty, tyaw, n_grid, ds = self.flat_path
        tc, ts = self.flat_trig
        st, f = self.stacked, self.flat
        return KernelTables(
            path=(tx, ty, tyaw, tc, ts, n_grid, 1.0 / ds),
            routes=(self.lengths, self.zone_lo, self.zone_hi),
            lanes=(self.n_routes, st["share"], st["share_multi"]),
            zones=(self.n_routes, f["last_zone_lo"], f["last_zone_hi"], st["conf"], st["conf_yields"],
                   st["conf_multi"]),
            entries=(self.entry_xy, self.entry_count, self.entry_routes, self.v_desired),
        )

    def diverge_lanes(self, length: float, width: float) -> tuple:
        """The ``lanes`` tuple with every shared segment that ends at a diverge extended by its clearance.

        Past the splitting point two diverging lanes are still closer than a box width
        for several metres (tangent arcs part quadratically: 0.25 m 2 m after the split,
        1.5 m after 5 m on Neuweiler), so a vehicle whose centre has just passed the
        split still blocks the other lane. Here the end of such a segment (``a1``,
        ``b1``) moves on, on both routes, by :meth:`diverge_clearance` of the pair; a
        segment that ends where a route ends is left as it is. ``SimConfig.diverge_leaders``
        switches the step and :func:`~isgmt_train.sim.dynamics.leaders` to this table
        (the leader kernel is unchanged; only its table differs).

        Parameters
        ----------
        length, width : float
            Vehicle box [m].

        Returns
        -------
        tuple
            ``(n_routes, share, share_multi)`` like ``kernel_tables.lanes``
            (:mod:`isgmt_train.sim._kernels`), built once per box size.
        """
        key = (float(length), float(width))
        cache = self._diverge_cache
        if key not in cache:
            ext = self.diverge_clearance(*key)  # (R, R, MAX_SHARED) [m]
            share = self.stacked["share"].copy()
            R = self.n_routes
            for k in range(MAX_SHARED):
                e = ext[:, :, k].reshape(R * R).astype(np.float32)
                share[k, :, 1] += e  # NaN rows (no segment k) stay NaN
                share[k, :, 3] += e
            cache[key] = (self.n_routes, np.ascontiguousarray(share), self.stacked["share_multi"])
        return cache[key]

    @functools.cached_property
    def _diverge_cache(self) -> dict:
        return {}

    def diverge_clearance(self, length: float, width: float, step: float = 0.05,
                          reach: float = 30.0) -> np.ndarray:
        """How far past the split [m] a vehicle on ``b`` still overlaps a vehicle on ``a`` just behind it.

        For each shared segment ``k`` of an ordered pair ``(a, b)`` whose lanes go on
        after it (a diverge): the largest offset ``e`` (on a grid of ``step``, up to
        ``reach``) such that the box of a vehicle centred at ``b1 + e`` on ``b`` overlaps
        the box of a vehicle centred at ``a1 + e − d`` on ``a`` for some ``d`` in
        ``[0, 2·length]`` (the follower up to two car lengths behind the leader's
        position mapped onto its route), plus ``step``. 0 for segments that end where a
        route ends and for a route with itself.

        Parameters
        ----------
        length, width : float
            Vehicle box [m].
        step, reach : float
            Grid step and largest offset searched [m].

        Returns
        -------
        ndarray of shape (R, R, MAX_SHARED), float64
            Clearance [m] (0 where there is no segment).
        """
        from isgmt_train.sim.collision import obb_overlap

        R = self.n_routes
        out = np.zeros((R, R, MAX_SHARED))
        es = np.arange(0.0, reach + 0.5 * step, step)
        ds = np.arange(0.0, 2.0 * length + 0.5 * step, 2 * step)
        for a, b, k in zip(*np.nonzero(self.share_ok), strict=True):
            a1, b1 = self.share_a1[a, b, k], self.share_b1[a, b, k]
            if a == b or a1 >= self.lengths[a] - 1e-6 or b1 >= self.lengths[b] - 1e-6:
                continue
            sb = np.minimum(b1 + es, self.lengths[b])
            sa = np.clip(a1 + es[:, None] - ds[None, :], 0.0, self.lengths[a])
            xb, yb, tb = poses(self, b, sb)
            xa, ya, ta = poses(self, a, sa)
            hit = obb_overlap(xa, ya, ta, xb[:, None], yb[:, None], tb[:, None], length, width).any(axis=1)
            if hit.any():
                out[a, b, k] = es[np.flatnonzero(hit)[-1]] + step
        return out

    @functools.cached_property
    def reward_params(self) -> RewardParams:
        """The social reward's parameters for this layout (``v_ref``; built once, not every step)."""
        return RewardParams(v_ref=self.v_ref)

    @functools.cached_property
    def relation_bits(self) -> dict[int, np.ndarray]:
        """``{1: shares a lane, 2: has a conflict zone}`` as bool arrays of shape (R·R,)."""
        return {1: (self.relation & 1).astype(bool), 2: (self.relation & 2).astype(bool)}

    @functools.cached_property
    def relation(self) -> np.ndarray:
        """Per ordered route pair ``a·R + b``: bit 1 = shares a lane, bit 2 = conflict zone."""
        R = self.n_routes
        share = self.share_ok.reshape(R * R, -1).any(axis=1)
        conf = self.conf_ok.reshape(R * R, -1).any(axis=1)
        return (share * 1 + conf * 2).astype(np.uint8)


def default_routes(scene, scenario: str) -> tuple[str, tuple[str, ...]]:
    """The ego route and social routes a scenario uses on ``scene`` by default.

    T-intersection: the ego turns left out of the stem (the non-priority approach) into
    the far main-road lane; social vehicles drive straight along the main road, both
    directions. Roundabout: the ego goes "straight" (second exit) from the first arm (by
    name); social vehicles take every route from the other arms.
    """
    routes = scene.routes
    names = sorted(routes)
    if normalise_scenario(scenario) == T_INTERSECTION:
        ego = [n for n in names if not routes[n].priority and routes[n].turn == "left"]
        social = tuple(n for n in names if routes[n].priority and routes[n].turn == "straight")
    else:
        ego = [n for n in names if routes[n].turn == "straight"]
        social = tuple(
            n for n in names
            if ego and routes[n].entry != routes[ego[0]].entry and routes[n].turn != "ring"
        )
    if not ego or not social:
        raise InputError(
            f"scene {getattr(scene, 'name', '?')!r} has no default {scenario} routes "
            f"(routes: {', '.join(names)}); pass ego_route= and social_routes= explicitly"
        )
    return ego[0], social


def _shared_segments(conflicts, lengths: Mapping[str, float]):
    """Shared-lane segments ``(a, b, a0, a1, b0, b1)`` of ordered pairs, from merge/diverge zones."""
    out = []
    by_pair: dict[tuple[str, str], list] = {}
    for c in conflicts:
        for cc in (c, c.swapped()):
            by_pair.setdefault((cc.route_a, cc.route_b), []).append(cc)
    for (a, b), cs in by_pair.items():
        joins = sorted((c for c in cs if c.kind == "merge"), key=lambda c: c.point_a)
        splits = sorted((c for c in cs if c.kind == "diverge"), key=lambda c: c.point_a)
        used = set()
        for m in joins:
            after = [d for d in splits if d.point_a > m.point_a and id(d) not in used]
            if after:
                d = after[0]
                used.add(id(d))
                a1, b1 = d.point_a, d.point_b
            else:
                rest = min(lengths[a] - m.point_a, lengths[b] - m.point_b)
                a1, b1 = m.point_a + rest, m.point_b + rest
            out.append((a, b, m.point_a, a1, m.point_b, b1))
        for d in splits:
            if id(d) in used:
                continue
            back = min(d.point_a, d.point_b)  # shared from the start of the shorter approach
            out.append((a, b, d.point_a - back, d.point_a, d.point_b - back, d.point_b))
    return out


def build_layout(
    scene,
    scenario: str = "t-intersection",
    ego_route: str | None = None,
    social_routes: Sequence[str] | None = None,
) -> Layout:
    """Compile ``scene`` into a :class:`Layout`.

    Parameters
    ----------
    scene : isgmt_data.scenes.Scene
        Routes, conflicts (``scene.conflicts``), ``v_ref`` and ``lane_width``.
    scenario : {"t-intersection", "roundabout"}
        Chooses the default routes (:func:`default_routes`).
    ego_route, social_routes : optional
        Route names overriding the defaults.
    """
    d_ego, d_social = default_routes(scene, scenario) if (ego_route is None or social_routes is None) else (None, None)
    ego_route = ego_route or d_ego
    social_routes = tuple(social_routes) if social_routes is not None else d_social
    names = sorted(scene.routes)
    for n in (ego_route, *social_routes):
        if n not in scene.routes:
            raise InputError(
                f"scene {getattr(scene, 'name', '?')!r} has no route {n!r}; routes: {', '.join(names)}"
            )
    idx = {n: i for i, n in enumerate(names)}
    R = len(names)
    table = PathTable.from_polylines([scene.routes[n].path for n in names], ds=TABLE_DS)
    lengths = np.array([scene.routes[n].path.length for n in names])
    lens = dict(zip(names, lengths.tolist(), strict=True))

    shape_s = (R, R, MAX_SHARED)
    share_ok = np.zeros(shape_s, bool)
    share = {k: np.zeros(shape_s) for k in ("a0", "a1", "b0", "b1")}
    count = np.zeros((R, R), int)
    for r in range(R):  # a route shares its whole lane with itself
        share_ok[r, r, 0] = True
        share["a1"][r, r, 0] = share["b1"][r, r, 0] = lengths[r]
        count[r, r] = 1
    for a, b, a0, a1, b0, b1 in _shared_segments(scene.conflicts, lens):
        i, j = idx[a], idx[b]
        k = count[i, j]
        if k >= MAX_SHARED:
            raise InputError(f"routes {a!r} and {b!r} share more than {MAX_SHARED} lane segments")
        share_ok[i, j, k] = True
        for key, val in zip(("a0", "a1", "b0", "b1"), (a0, a1, b0, b1), strict=True):
            share[key][i, j, k] = val
        count[i, j] += 1

    shape_c = (R, R, MAX_CONFLICTS)
    conf_ok = np.zeros(shape_c, bool)
    conf = {k: np.zeros(shape_c) for k in ("alo", "ahi", "blo", "bhi")}
    a_yields = np.zeros(shape_c, bool)
    ccount = np.zeros((R, R), int)
    zones: list[list[tuple[float, float]]] = [[] for _ in range(R)]
    for c0 in scene.conflicts:
        if c0.kind == "diverge":
            continue
        for c in (c0, c0.swapped()):
            i, j = idx[c.route_a], idx[c.route_b]
            k = ccount[i, j]
            if k >= MAX_CONFLICTS:
                raise InputError(
                    f"routes {c.route_a!r} and {c.route_b!r} have more than {MAX_CONFLICTS} conflict zones"
                )
            # a merge zone ends where the lanes join: from there on it is car following
            ahi = c.point_a if c.kind == "merge" else c.s_a[1]
            bhi = c.point_b if c.kind == "merge" else c.s_b[1]
            conf_ok[i, j, k] = True
            conf["alo"][i, j, k], conf["ahi"][i, j, k] = c.s_a[0], ahi
            conf["blo"][i, j, k], conf["bhi"][i, j, k] = c.s_b[0], bhi
            if c.yielder is not None:
                a_yields[i, j, k] = c.yielder == c.route_a
            else:  # equal rank: a fixed tie-break keeps two vehicles from waiting on each other
                a_yields[i, j, k] = c.route_a > c.route_b
            ccount[i, j] += 1
            zones[i].append((c.s_a[0], ahi))
    n_z = max(1, max(len(z) for z in zones))
    zone_lo = np.full((R, n_z), np.nan)
    zone_hi = np.full((R, n_z), np.nan)
    for r, z in enumerate(zones):
        for k, (lo, hi) in enumerate(z):
            zone_lo[r, k], zone_hi[r, k] = lo, hi

    social_idx = np.array([idx[n] for n in social_routes], dtype=np.int64)
    entries = sorted({scene.routes[n].entry for n in social_routes})
    per_entry = [[idx[n] for n in social_routes if scene.routes[n].entry == e] for e in entries]
    width = max(len(p) for p in per_entry)
    entry_routes = np.full((len(entries), width), -1, dtype=np.int64)
    for e, p in enumerate(per_entry):
        entry_routes[e, : len(p)] = p
    entry_xy = np.array([table.xy[p[0], 0] for p in per_entry])
    v_desired = np.array([scene.routes[n].v_desired for n in names])
    return Layout(
        scene=scene, names=names, table=table, lengths=lengths, v_desired=v_desired,
        ego_route=idx[ego_route], social_routes=social_idx, entry_routes=entry_routes,
        entry_count=np.array([len(p) for p in per_entry]), entry_xy=entry_xy,
        share_ok=share_ok, share_a0=share["a0"], share_a1=share["a1"], share_b0=share["b0"],
        share_b1=share["b1"], conf_ok=conf_ok, conf_alo=conf["alo"], conf_ahi=conf["ahi"],
        conf_blo=conf["blo"], conf_bhi=conf["bhi"], conf_a_yields=a_yields,
        zone_lo=zone_lo, zone_hi=zone_hi, v_ref=float(scene.v_ref),
        lane_width=float(scene.lane_width),
    )


@functools.lru_cache(maxsize=16)
def _cached_layout(scene_name: str, scenario: str, ego_route, social_routes) -> Layout:
    try:
        from isgmt_data.scenes import get_scene
    except ImportError as exc:  # pragma: no cover - the scene module is a sibling stage
        raise InputError(
            "isgmt_data.scenes.get_scene is not available; build a Layout from a Scene with "
            "isgmt_train.sim.scenarios.build_layout"
        ) from exc
    return build_layout(get_scene(scene_name), scenario, ego_route, social_routes)


def layout_for(config) -> Layout:
    """The (cached) layout of a :class:`~isgmt_train.sim.config.SimConfig`."""
    return _cached_layout(config.scene_name, config.scenario, config.ego_route, config.social_routes)


def poses(layout: Layout, route, s):
    """Position [m] and heading [rad] of vehicles at arc lengths ``s`` on ``route``.

    Linear interpolation between the grid points of the layout's ``PathTable`` (whose
    ``xy`` / ``yaw`` it reads as flat 1-d tables, :func:`isgmt_train.sim._kernels.pose`)
    and the heading of the grid point below. Within the last grid step of a route (under
    ``TABLE_DS``) it interpolates toward the route's end point over a whole step, where
    ``PathTable.position`` is exact; the two differ there by at most ``TABLE_DS / 4``
    (6 cm, at the route's last point, where a vehicle leaves the scene), and the
    simulator keeps its lookup so rollouts stay bit-identical.

    Returns
    -------
    x, y, yaw : ndarray of the shape of ``s``
    """
    x, y, yaw, _, _ = poses_trig(layout, route, s)
    return x, y, yaw


def poses_trig(layout: Layout, route, s):
    """:func:`poses` plus ``cos(yaw)`` and ``sin(yaw)``, gathered from the layout's tables.

    Returns
    -------
    x, y, yaw, cos_yaw, sin_yaw : ndarray of the shape of ``s``
        Position [m], heading [rad] and its cosine / sine.
    """
    route, s = np.broadcast_arrays(np.asarray(route, np.int64), np.asarray(s, np.float64))
    out = tuple(np.empty(s.size) for _ in range(5))
    _kernels.poses_array(np.ascontiguousarray(route).reshape(-1), np.ascontiguousarray(s).reshape(-1),
                         layout.kernel_tables.path, out)
    return tuple(q.reshape(s.shape) for q in out)
