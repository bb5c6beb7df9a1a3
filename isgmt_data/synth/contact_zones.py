"""Contact zones: where two routes' vehicle boxes can touch although their lanes never meet.

The scene's conflict zones (:mod:`isgmt_data.scenes.conflicts`) come from the lane
centre lines: two routes conflict where the lines come closer than a lane width. A
rigid box on a tight turn sweeps beyond its lane, so two routes whose lines stay a lane
apart can still bring their boxes together: at a roundabout arm the exiting vehicle's
box and that of a vehicle waiting on the entry lane beside it, at a T-intersection a
long vehicle turning into the minor road and the car waiting at that road's give-way
line. With no zone there nobody yields, both drive on until the overlap hold
(:func:`~isgmt_data.synth.right_of_way.hold_overlaps`) stops them, and they hold each
other for the rest of the recording (measured: the Neuweiler ring locked after ≈ 7 min,
Heckstraße after 40 s, ``docs/synthetic-data.md``).

:func:`contact_zones` finds these places from the boxes themselves (the largest vehicle
of the traffic, grown by the hold's margin, at every 0.5 m of both routes) and gives
each one a yielder, so that the right of way treats them like any other zone. They live
in the synthetic drivers' :class:`~isgmt_data.synth.right_of_way.ZoneTable` only, not in
:attr:`Scene.conflicts` (the simulator's scenes stay as they are).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isgmt_data.scenes.boxes import boxes_overlap

__all__ = ["CONTACT_DS", "ContactZone", "contact_zones"]

#: Sampling step of the routes for the box contact search [m].
CONTACT_DS: float = 0.5


@dataclass(frozen=True)
class ContactZone:
    """One place where the boxes of two routes can touch.

    Attributes
    ----------
    route_a, route_b : str
    s_a, s_b : tuple of float
        Extent on each route in bumper terms [m]: a vehicle of the largest size is in
        the zone while its front is past ``s[0]`` and its rear not past ``s[1]``.
    yielder : str
        The route that gives way: the minor road to the main road, else the one that
        meets the zone earlier in its route (entering, against one that is leaving).
    """

    route_a: str
    route_b: str
    s_a: tuple[float, float]
    s_b: tuple[float, float]
    yielder: str


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive index ranges of the True runs of a 1-d boolean mask."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(), strict=True))


def contact_zones(
    scene,
    names: list[str],
    length: float,
    width: float,
    margin: float,
    apart: float = 1.5,
    min_extent: float = 1.0,
    ds: float = CONTACT_DS,
) -> list[ContactZone]:
    """Places where boxes of two routes touch and no conflict zone of the scene covers.

    Parameters
    ----------
    scene : Scene
    names : list of str
        Routes to consider.
    length, width : float
        Size of the largest vehicle [m].
    margin : float
        Boxes grown by this on every side [m] (the overlap hold's margin).
    apart : float
        Only box positions whose centres are at least this far from the other route's
        centre line count [m]: closer, the two share or join a lane, where car following
        and the scene's merge and crossing zones already order them.
    min_extent : float
        Contacts shorter than this on both routes [m] are grazes of corners, left to
        the overlap hold (which lets touching boxes slide past each other).
    ds : float
        Sampling step along each route [m].

    Returns
    -------
    list of ContactZone
        Pairs of routes from different entries; one per run of contact along the first
        route, unless a crossing, merge or diverge of the same pair overlaps it on both
        routes.
    """
    routes = [scene.routes[n] for n in names]
    s = [np.linspace(0.0, r.path.length, max(int(np.ceil(r.path.length / ds)), 1) + 1) for r in routes]
    xy = [r.path.position(si) for r, si in zip(routes, s, strict=True)]
    hd = [r.path.heading(np.minimum(si, r.path.length - 1e-9)) for r, si in zip(routes, s, strict=True)]
    reach = 2.0 * (0.5 * np.hypot(length, width) + margin)
    known: dict[tuple[str, str], list[tuple[tuple[float, float], tuple[float, float]]]] = {}
    # diverges too: two routes that split there shared a lane up to it, where car
    # following orders them, as on the lanes of one entry. A contact zone at the split
    # made the one ahead yield to the one behind it in the same lane, which could not
    # pass it (measured: the Neuweiler ring locked, seed 5, after 133 s)
    for c in scene.conflicts:  # a scene's conflicts (≤ ~100), not vehicles
        known.setdefault((c.route_a, c.route_b), []).append((c.s_a, c.s_b))
        known.setdefault((c.route_b, c.route_a), []).append((c.s_b, c.s_a))
    half = 0.5 * length
    out: list[ContactZone] = []
    for i in range(len(routes)):  # pairs of routes of one scene, not vehicles
        for j in range(i + 1, len(routes)):
            a, b = routes[i], routes[j]
            if a.entry == b.entry:  # one lane until they split: car following orders them
                continue
            d = np.linalg.norm(xy[i][:, None, :] - xy[j][None, :, :], axis=2)
            off_a, off_b = d.min(axis=1), d.min(axis=0)
            ia, ib = np.nonzero((d < reach) & (off_a >= apart)[:, None] & (off_b >= apart)[None, :])
            if len(ia) == 0:
                continue
            n = len(ia)
            hit = boxes_overlap(xy[i][ia], hd[i][ia], np.full(n, length), np.full(n, width),
                                xy[j][ib], hd[j][ib], np.full(n, length), np.full(n, width), margin)
            ia, ib = ia[hit], ib[hit]
            if len(ia) == 0:
                continue
            rows = np.zeros(len(s[i]), bool)
            rows[ia] = True
            for r0, r1 in _runs(rows):
                m = (ia >= r0) & (ia <= r1)
                ca = (float(s[i][r0]), float(s[i][r1]))
                cb = (float(s[j][ib[m]].min()), float(s[j][ib[m]].max()))
                if ca[1] - ca[0] < min_extent and cb[1] - cb[0] < min_extent:
                    continue  # a graze of corners: the overlap hold handles it
                # centre ranges of the contact -> bumper terms (front past the start,
                # rear not past the end, for the largest vehicle)
                za = (ca[0] + half, max(ca[1] - half, ca[0] + half))
                zb = (cb[0] + half, max(cb[1] - half, cb[0] + half))
                if any(k[0][0] <= ca[1] + half and ca[0] - half <= k[0][1]
                       and k[1][0] <= cb[1] + half and cb[0] - half <= k[1][1]
                       for k in known.get((a.name, b.name), [])):
                    continue  # a crossing, merge or diverge of the pair is already there
                if a.priority != b.priority:
                    y = b.name if a.priority else a.name
                else:
                    y = a.name if ca[0] / a.path.length <= cb[0] / b.path.length else b.name
                out.append(ContactZone(a.name, b.name, za, zb, y))
    return out
