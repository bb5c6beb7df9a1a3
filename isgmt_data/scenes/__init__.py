"""Scene geometry of the inD / rounD locations: routes, conflict zones, backgrounds.

>>> from isgmt_data.scenes import get_scene
>>> scene = get_scene("heckstrasse")
>>> scene.route_names()
['E-S', 'E-W', 'S-E', 'S-W', 'W-E', 'W-S']

The layouts are plausible stand-ins (the surveyed maps are not available); see
``docs/scenes.md`` for pictures and which route is which.
"""

from isgmt_data.scenes.conflicts import distance_profile, find_conflicts, path_conflicts
from isgmt_data.scenes.geometry import PathTable, Polyline, arc, project_to_polylines
from isgmt_data.scenes.locations import LANE_WIDTH, get_scene, list_scenes
from isgmt_data.scenes.render import draw_scene, render_background
from isgmt_data.scenes.scene import A_LAT_MAX, Conflict, Route, Scene

__all__ = [
    "A_LAT_MAX",
    "LANE_WIDTH",
    "Conflict",
    "PathTable",
    "Polyline",
    "Route",
    "Scene",
    "arc",
    "distance_profile",
    "draw_scene",
    "find_conflicts",
    "get_scene",
    "list_scenes",
    "path_conflicts",
    "project_to_polylines",
    "render_background",
]
