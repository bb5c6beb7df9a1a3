"""Contact zones: where boxes of two routes touch although their lanes never meet."""

from __future__ import annotations

import numpy as np
import pytest

from isgmt_data.scenes import get_scene
from isgmt_data.scenes.boxes import boxes_overlap
from isgmt_data.synth.contact_zones import contact_zones
from isgmt_data.synth.right_of_way import RightOfWayConfig

_TRUCK = (9.0, 2.6)
_MARGIN = 0.3


@pytest.fixture(scope="module", params=["heckstrasse", "neuweiler"])
def zones(request):
    sc = get_scene(request.param)
    return sc, contact_zones(sc, sc.route_names(), *_TRUCK, _MARGIN)


def test_the_boxes_touch_at_the_start_of_every_contact_zone(zones):
    sc, zs = zones
    assert zs
    half = 0.5 * _TRUCK[0]
    for z in zs:
        a, b = sc.routes[z.route_a], sc.routes[z.route_b]
        assert a.entry != b.entry
        # bumper terms back to box centres: the first contact on a, anywhere on b's run
        # (its centre range ends at s_b[1] + half, or within a length of its start when
        # the run is shorter than the vehicle); found on 0.5-m samples, checked on 5 cm
        ca = np.array([z.s_a[0] - half])
        hi = z.s_b[1] + half if z.s_b[1] > z.s_b[0] else z.s_b[0] + half
        cb = np.clip(np.arange(z.s_b[0] - half - 0.5, hi + 0.5, 0.05), 0.0, b.path.length)
        n = len(cb)
        hit = boxes_overlap(np.repeat(a.path.position(ca), n, axis=0), np.repeat(a.path.heading(ca), n),
                            np.full(n, _TRUCK[0]), np.full(n, _TRUCK[1]),
                            b.path.position(cb), b.path.heading(np.minimum(cb, b.path.length - 1e-9)),
                            np.full(n, _TRUCK[0]), np.full(n, _TRUCK[1]), _MARGIN + 0.05)
        assert hit.any(), z


def test_who_yields_at_a_contact_zone(zones):
    sc, zs = zones
    if sc.kind == "roundabout":
        # a car waiting on the E entry beside one leaving the ring at the E exit
        z = next(z for z in zs if {z.route_a, z.route_b} == {"E-N", "N-E"} and min(z.s_a) < 50.0)
        assert z.yielder == "E-N"  # the entering one yields to the leaving one
    else:
        # a truck turning right into the stem and the car waiting at the stem's line
        z = next(z for z in zs if {z.route_a, z.route_b} == {"S-W", "W-S"})
        assert z.yielder == "S-W"  # the minor road yields


def test_no_contact_zone_where_two_routes_split_from_a_shared_lane(zones):
    # past a diverge the two were in one lane, ordered by car following; a contact zone
    # at the split made the one ahead yield to the one behind it, which could not pass
    # (the Neuweiler ring locked, seed 5, after 133 s)
    sc, zs = zones
    size = RightOfWayConfig().contact_size
    zs = contact_zones(sc, sc.route_names(), *size, _MARGIN)  # the drivers' own zones
    half = 0.5 * size[0]
    for z in zs:
        for c in sc.conflicts:
            if c.kind != "diverge" or {c.route_a, c.route_b} != {z.route_a, z.route_b}:
                continue
            sa, sb = (c.s_a, c.s_b) if c.route_a == z.route_a else (c.s_b, c.s_a)
            on_a = sa[0] <= z.s_a[1] and z.s_a[0] - 2 * half <= sa[1]
            on_b = sb[0] <= z.s_b[1] and z.s_b[0] - 2 * half <= sb[1]
            assert not (on_a and on_b), (z, c)
    if sc.kind == "roundabout":
        assert not any({z.route_a, z.route_b} == {"N-E", "E-S"} for z in zs)
