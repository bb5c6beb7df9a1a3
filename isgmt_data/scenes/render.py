"""Background image of a scene (in the levelX pixel frame) and a matplotlib drawing helper.

:func:`render_background` draws a plausible top view from the lanes alone: grey asphalt
within half a lane width of every route's centre line (and the ring road of a
roundabout), green elsewhere, white edge lines. Pixel ``(col, row)`` covers the local
point ``((col + 0.5) · m_px, -(row + 0.5) · m_px)`` with ``m_px = orthoPxToMeter ·
scale_down``, the mapping of the datasets' own ``XX_background.png``, so the positions of
a recording land on its roads.
"""

from __future__ import annotations

import numpy as np

from isgmt_data.scenes.scene import Scene
from isgmt_data.shapes import T_INTERSECTION

_ASPHALT = np.array([96.0, 96.0, 100.0])
_GRASS = np.array([86.0, 122.0, 64.0])
_ISLAND = np.array([74.0, 112.0, 58.0])
_WHITE = np.array([235.0, 235.0, 235.0])
#: Width of painted edge lines [m].
EDGE_LINE: float = 0.15
#: How far route ends are drawn beyond the route (arms run off the image) [m].
_RUN_OFF: float = 30.0


def _centre_line_mask(scene: Scene, shape: tuple[int, int]) -> np.ndarray:
    """Pixels holding a sample of some route centre line (arms extended off the image)."""
    h_px, w_px = shape
    m_px = scene.m_per_px
    pts = []
    for r in scene.routes.values():
        p = r.path.points
        # extend the first and last segment so the arms reach the image border
        d0 = p[0] - p[1]
        d1 = p[-1] - p[-2]
        n_off = int(_RUN_OFF / (0.25 * m_px)) + 1
        head = p[0] + np.outer(np.linspace(_RUN_OFF, 0, n_off), d0 / np.linalg.norm(d0))
        tail = p[-1] + np.outer(np.linspace(0, _RUN_OFF, n_off), d1 / np.linalg.norm(d1))
        pts.append(head)
        pts.append(r.path.resample(0.25 * m_px))
        pts.append(tail)
    xy = np.vstack(pts)
    px = scene.to_pixels(xy)
    col = np.floor(px[:, 0]).astype(np.int64)
    row = np.floor(px[:, 1]).astype(np.int64)
    ok = (col >= 0) & (col < w_px) & (row >= 0) & (row < h_px)
    mask = np.zeros(shape, dtype=bool)
    mask[row[ok], col[ok]] = True
    return mask


def road_distance(scene: Scene) -> np.ndarray:
    """Distance [m] from every background pixel centre to the nearest route centre line.

    Returns
    -------
    ndarray of shape (H, W), float32
    """
    from scipy.ndimage import distance_transform_edt

    w_px, h_px = scene.image_size
    mask = _centre_line_mask(scene, (h_px, w_px))
    return distance_transform_edt(~mask, sampling=scene.m_per_px).astype(np.float32)


def road_mask(scene: Scene) -> np.ndarray:
    """Boolean (H, W) mask of the asphalt pixels: lanes and, at roundabouts, the ring road."""
    w_px, h_px = scene.image_size
    # half a pixel of slack: two opposite lanes exactly one lane width apart must leave
    # no unpainted seam between them
    road = road_distance(scene) <= scene.lane_width / 2 + 0.5 * scene.m_per_px
    if scene.ring is not None:
        rc = _ring_radius_grid(scene, (h_px, w_px))
        road |= (rc >= scene.ring[0]) & (rc <= scene.ring[2])
    return road


def _ring_radius_grid(scene: Scene, shape: tuple[int, int]) -> np.ndarray:
    h_px, w_px = shape
    m_px = scene.m_per_px
    x = (np.arange(w_px) + 0.5) * m_px - scene.centre[0]
    y = -(np.arange(h_px) + 0.5) * m_px - scene.centre[1]
    return np.hypot(x[None, :], y[:, None]).astype(np.float32)


def render_background(scene: Scene, seed: int = 0, noise: float = 4.0) -> np.ndarray:
    """A plausible top view of ``scene`` in the dataset's background pixel frame.

    Parameters
    ----------
    scene : Scene
    seed : int
        Seed of the faint texture noise (the same seed gives the same bytes).
    noise : float
        Standard deviation of that noise [grey levels]; 0 for flat colours (small PNGs).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
        ``(H, W) = scene.image_size[::-1]``; pixel ``[row, col]`` shows the local point
        ``((col + 0.5) · m_px, -(row + 0.5) · m_px)`` [m].
    """
    from scipy.ndimage import distance_transform_edt

    w_px, h_px = scene.image_size
    road = road_mask(scene)
    # distance of each road pixel to the nearest non-road pixel gives the edge lines
    inner = distance_transform_edt(road, sampling=scene.m_per_px)
    edge = road & (inner <= EDGE_LINE + scene.m_per_px)
    img = np.empty((h_px, w_px, 3), dtype=np.float64)
    img[:] = _GRASS
    if scene.ring is not None:
        rc = _ring_radius_grid(scene, (h_px, w_px))
        img[rc < scene.ring[0]] = _ISLAND
    img[road] = _ASPHALT
    img[edge] = _WHITE
    if noise > 0:
        rng = np.random.default_rng(seed)
        img += rng.normal(0.0, noise, size=(h_px, w_px, 1))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def save_background(scene: Scene, path, seed: int = 0) -> None:
    """Write :func:`render_background` as a PNG (atomically), like a dataset's ``XX_background.png``."""
    from PIL import Image

    from isgmt_data._atomic import atomic_path

    with atomic_path(path) as tmp:
        Image.fromarray(render_background(scene, seed=seed)).save(tmp, format="PNG")


def draw_scene(
    ax,
    scene: Scene,
    *,
    background: bool = True,
    routes=None,
    conflicts: bool = True,
    labels: bool = True,
    highlight: str | None = None,
) -> None:
    """Draw a scene on a matplotlib axis in local metres.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    scene : Scene
    background : bool
        Show :func:`render_background` under the lanes (placed with its pixel mapping).
    routes : sequence of str, optional
        Routes to draw (default all), each in its own colour with an arrow at its end.
    conflicts : bool
        Mark the conflict points: red x = cross, black o = merge, black triangle = diverge.
    labels : bool
        Arm names at the arms' ends and a legend of the routes.
    highlight : str, optional
        A route drawn thicker (e.g. the simulator's ego route).
    """
    import matplotlib.pyplot as plt

    names = list(routes) if routes is not None else scene.route_names()
    if background:
        w_px, h_px = scene.image_size
        m = scene.m_per_px
        ax.imshow(
            render_background(scene, noise=0.0),
            extent=(0, w_px * m, -h_px * m, 0),
            origin="upper",
            interpolation="nearest",
        )
    cmap = plt.get_cmap("tab20" if len(names) > 10 else "tab10")
    for i, n in enumerate(names):
        p = scene.routes[n].path.points
        c = cmap(i % cmap.N)
        lw = 3.0 if n == highlight else 1.3
        ax.plot(p[:, 0], p[:, 1], color=c, lw=lw, label=n + (" (ego)" if n == highlight else ""))
        tip = p[-1] - 4 * (p[-1] - p[-2]) / np.linalg.norm(p[-1] - p[-2])
        ax.annotate("", xy=p[-1], xytext=tip, arrowprops=dict(arrowstyle="-|>", color=c, lw=lw))
    if conflicts:
        style = {"cross": ("x", "red"), "merge": ("o", "black"), "diverge": ("^", "black")}
        shown = set()
        for cf in scene.conflicts:
            if cf.route_a not in names or cf.route_b not in names:
                continue
            xy = scene.routes[cf.route_a].path.position(cf.point_a)
            mk, col = style[cf.kind]
            ax.plot(
                xy[0],
                xy[1],
                mk,
                color=col,
                ms=6,
                mfc="none",
                mew=1.2,
                label=cf.kind if cf.kind not in shown else None,
            )
            shown.add(cf.kind)
    if labels:
        c0 = np.asarray(scene.centre)
        for arm in sorted({r.entry for r in scene.routes.values()}):
            start = next(r for r in scene.routes.values() if r.entry == arm).path.points[0]
            d = start - c0
            pos = c0 + d * (1 - 6.0 / np.linalg.norm(d))
            ax.text(
                pos[0],
                pos[1],
                arm,
                fontsize=11,
                weight="bold",
                ha="center",
                va="center",
                color="white",
                bbox=dict(boxstyle="round", fc="black", alpha=0.6),
            )
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    ex = scene.extent
    ax.set_xlim(ex[0], ex[1])
    ax.set_ylim(ex[2], ex[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def save_scene_figure(scene: Scene, path, highlight: str | None = None, dpi: int = 110) -> None:
    """Write a PNG picture of ``scene`` (background, routes, conflict points), atomically."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from isgmt_data._atomic import atomic_path

    ex = scene.extent
    aspect = (ex[3] - ex[2]) / (ex[1] - ex[0])
    fig, ax = plt.subplots(figsize=(9.2, max(3.5, 8.0 * aspect) + 0.6))
    try:
        draw_scene(ax, scene, highlight=highlight)
        ax.set_title(
            f"{scene.name} ({scene.dataset} location {scene.location_id}, {scene.kind})",
            fontsize=10,
        )
        fig.tight_layout()
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    finally:
        plt.close(fig)


def write_scene_figures(out_dir, names=None) -> list:
    """Write ``<out_dir>/<scene>.png`` for every scene (the pictures of ``docs/scenes.md``).

    The T-intersections highlight the simulator's ego route (left turn out of the stem).
    Returns the written paths.
    """
    from pathlib import Path

    from isgmt_data.scenes.locations import get_scene, list_scenes

    out = []
    for n in names or list_scenes():
        sc = get_scene(n)
        ego = None
        if sc.kind == T_INTERSECTION:
            ego = next(r.name for r in sc.routes.values() if not r.priority and r.turn == "left")
        path = Path(out_dir) / f"{sc.name}.png"
        save_scene_figure(sc, path, highlight=ego)
        out.append(path)
    return out
