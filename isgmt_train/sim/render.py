"""Rendering: RGB frames of one world and GIFs of a rollout (matplotlib + Pillow).

Lanes come from the scene's own drawing (``isgmt_data.scenes.draw_scene``); vehicles are
their oriented boxes, social vehicles coloured by β (blue = aggressive β = −1, red =
cooperative β = 3), the ego in bright green with a black edge.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from isgmt_data._atomic import atomic_path
from isgmt_data.behaviour import BETA_MAX, BETA_MIN


def _box(x, y, yaw, length, width):
    c, s = np.cos(yaw), np.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    return np.stack([x + corners[:, 0] * c - corners[:, 1] * s,
                     y + corners[:, 0] * s + corners[:, 1] * c], axis=1)


def render_frame(state, world: int = 0, size: tuple[int, int] = (480, 400), title: str | None = None,
                 background: bool = False) -> np.ndarray:
    """Draw one world of a state.

    Parameters
    ----------
    state : WorldState
    world : int
        Which world.
    size : (int, int)
        Frame width and height [px].
    title : str, optional
    background : bool
        Draw the scene's background picture under the lanes (slower).

    Returns
    -------
    ndarray of shape (height, width, 3), uint8
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from isgmt_data.scenes import draw_scene

    cfg, lay = state.config, state.layout
    dpi = 80
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    scene = lay.scene
    draw_scene(ax, scene, background=background, routes=[lay.names[r] for r in sorted({lay.ego_route, *lay.social_routes.tolist()})],
               conflicts=False, labels=False, highlight=lay.names[lay.ego_route])
    cmap = matplotlib.colormaps["coolwarm"]
    for k in np.flatnonzero(state.valid[world]):
        pts = _box(state.x[world, k], state.y[world, k], state.yaw[world, k], cfg.vehicle_length, cfg.vehicle_width)
        if k == 0:
            patch = Polygon(pts, closed=True, facecolor="#22dd22", edgecolor="black", lw=1.5, zorder=5)
        else:
            b = (state.beta[world, k] - BETA_MIN) / (BETA_MAX - BETA_MIN)
            patch = Polygon(pts, closed=True, facecolor=cmap(float(np.clip(b, 0, 1))), edgecolor="k", lw=0.5, zorder=4)
        ax.add_patch(patch)
    ext = getattr(scene, "extent", None)
    if ext is not None:
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_axis_off()
    t = float(state.t[world]) * cfg.dt
    beta_txt = "β per vehicle" if cfg.beta_mode == "vehicle" else f"β = {state.world_beta[world]:+.2f}"
    label = title if title is not None else f"{cfg.scenario}  t = {t:4.1f} s  {beta_txt}"
    ax.text(0.02, 0.97, label, transform=ax.transAxes, va="top", fontsize=9,
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: int = 10) -> Path:
    """Write RGB frames (each (H, W, 3) uint8) as an animated GIF, atomically."""
    from PIL import Image

    path = Path(path)
    images = [Image.fromarray(f) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(1000 / fps), loop=0)
    return path


def rollout_gif(scenario: str, path: str | Path, seed: int = 0, steps: int = 200, every: int = 2,
                ego_action: int | None = None, background: bool = True, **config) -> Path:
    """Simulate one world and save a GIF (frame every ``every`` steps of 0.1 s).

    ``ego_action`` None: a simple scripted ego (slow before the conflict zone while a
    vehicle is near, fast otherwise) so the GIF shows an interaction, not a crash.
    """
    from isgmt_train.sim import core
    from isgmt_train.sim.config import SimConfig
    cfg = SimConfig.from_kwargs(scenario=scenario, **config)
    st = core.reset(cfg, seed, 1)
    frames = [render_frame(st, background=background)]
    for k in range(steps):
        if ego_action is None:
            obs = core.ego_observation(st)[0]
            near = obs[8] > 0 and np.hypot(obs[9], obs[10]) * cfg.obs_range < 25.0
            a = 0 if (near and 0 < obs[2] * cfg.obs_range < 8.0) else len(cfg.ego_speeds) - 1
        else:
            a = ego_action
        st, _, te, tr, _ = core.step(st, np.array([a]))
        if k % every == 0 or te[0] or tr[0]:
            frames.append(render_frame(st, background=background))
        if te[0] or tr[0]:
            break
    return save_gif(frames, path)
