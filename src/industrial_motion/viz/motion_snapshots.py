"""Snapshots of a finished run: one image per motion, rendered after the run while nothing moves.

Each image shows the robot where the motion ended (the last measured positions; the start for a
motion that never ran), translucent poses along the plan, the planned TCP path (blue), the executed
TCP path (orange dashes over the blue, FK of the measured positions: both show where they
coincide, see :func:`industrial_motion.viz.snapshot.dashes`), start and goal markers, the scene, a caption
(number, motion, type, result) and a legend. A failed motion gets a red caption and a red frame.

Obstacles that float above the table get a support post drawn under them (drawing only: the posts
are not collision objects, the legend says so), so the picture does not show a box hovering in air.

All images share one :class:`industrial_motion.viz.snapshot.OffscreenRenderer` (one GL context).
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from industrial_motion.viz.meshes import cylinder_mesh
from industrial_motion.viz.gl_renderer import write_png
from industrial_motion.viz.snapshot import PLANNED_PATH_COLOR, RenderStyle, Shape, motion_view

EXECUTED_PATH_COLOR = (0.91, 0.35, 0.05, 1.0)   # RGBA, orange like the plots' "actual"
SUPPORT_COLOR = (0.42, 0.45, 0.50, 1.0)         # RGBA, support posts under floating obstacles
SUPPORT_RADIUS = 0.012                          # m
FLOAT_THRESHOLD = 0.005                         # m, an obstacle whose bottom is this far above z = 0 gets a post
FAIL_RGB = (201, 42, 42)
PASS_RGB = (47, 158, 68)
FONT = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"
CAPTION_HEIGHT = 34                             # px, band above the image
FRAME = 6                                       # px, red frame of a failed motion
GHOSTS = 4                                      # translucent poses along the plan
PATH_SPACING = 0.002                            # m, path points kept for the tubes (arc length between them)


@dataclass(frozen=True)
class SnapshotInfo:
    """What the caption of one snapshot says.

    Attributes
    ----------
    index : int, 1-based motion number; name, motion_type : str; result : str (the result name)
    succeeded : bool; detail : str, e.g. "250 mm/s" or the failure message
    """

    index: int
    name: str
    motion_type: str
    result: str
    succeeded: bool
    detail: str = ""


def decimate(points, spacing=PATH_SPACING):
    """The points of a polyline (N, 3) m where its arc length crosses a multiple of ``spacing``, plus both ends."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 3:
        return p
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    step = np.floor(s / spacing)
    keep = np.concatenate([[True], step[1:] != step[:-1]])
    keep[-1] = True
    return p[keep]


def support_posts(scene_shapes, floor_z=0.0):
    """Cylinders from ``floor_z`` (m) up to the bottom of every scene shape that floats above it."""
    out = []
    for sh in scene_shapes:
        p, _ = sh.mesh.triangles(sh.pose)
        bottom = float(p[:, 2].min())
        if bottom - floor_z <= FLOAT_THRESHOLD:
            continue
        centre = 0.5 * (p[:, :2].min(axis=0) + p[:, :2].max(axis=0))
        pose = np.eye(4)
        pose[:3, 3] = [centre[0], centre[1], 0.5 * (floor_z + bottom)]
        out.append(Shape(cylinder_mesh(SUPPORT_RADIUS, bottom - floor_z, segments=20), pose, SUPPORT_COLOR,
                         f"{sh.name}/support"))
    return out


def _font(size):
    from PIL import ImageFont

    try:
        return ImageFont.truetype(FONT, size)
    except OSError:
        return ImageFont.load_default(size=size)


def annotate(image, info: SnapshotInfo, has_executed, has_supports):
    """The rendered (H, W, 3) uint8 image with the caption band above it, a legend, and a red frame on a failure."""
    from PIL import Image, ImageDraw

    body = Image.fromarray(image)
    w, h = body.size
    out = Image.new("RGB", (w, h + CAPTION_HEIGHT), (255, 255, 255))
    out.paste(body, (0, CAPTION_HEIGHT))
    draw = ImageDraw.Draw(out)
    head = f"{info.index}. {info.name} ({info.motion_type}{', ' + info.detail if info.detail else ''}): "
    draw.text((10, 8), head, fill=(33, 37, 41), font=_font(16))
    x = 10 + draw.textlength(head, font=_font(16))
    draw.text((x, 8), info.result if info.succeeded else f"FAILED {info.result}",
              fill=PASS_RGB if info.succeeded else FAIL_RGB, font=_font(16))
    entries = [("planned TCP path", PLANNED_PATH_COLOR), ("start", (0.15, 0.65, 0.25, 1)), ("goal", (0.85, 0.2, 0.1, 1))]
    if has_executed:
        entries.insert(1, ("executed TCP path (measured), dashed", EXECUTED_PATH_COLOR))
    if has_supports:
        entries.append(("support post (drawing only)", SUPPORT_COLOR))
    font = _font(12)
    box_w = 24 + max(draw.textlength(t, font=font) for t, _ in entries)
    y0 = CAPTION_HEIGHT + 10
    draw.rectangle([w - box_w - 18, y0, w - 8, y0 + 8 + 18 * len(entries)], fill=(255, 255, 255),
                   outline=(206, 212, 218))
    for k, (text, rgba) in enumerate(entries):
        y = y0 + 6 + 18 * k
        rgb = tuple(int(round(255 * c)) for c in rgba[:3])
        draw.rectangle([w - box_w - 10, y + 3, w - box_w + 2, y + 13], fill=rgb)
        draw.text((w - box_w + 8, y), text, fill=(33, 37, 41), font=font)
    if not info.succeeded:
        for k in range(FRAME):
            draw.rectangle([k, k, w - 1 - k, h + CAPTION_HEIGHT - 1 - k], outline=FAIL_RGB)
    return np.asarray(out)


def render_motion_snapshot(renderer, model, planned_q, executed_q, scene_shapes, info: SnapshotInfo, path,
                           width=800, height=600, visual=None):
    """Render one motion's snapshot to ``path`` (PNG) and return the path.

    Parameters
    ----------
    renderer : OffscreenRenderer (reused across images)
    planned_q : (K, n) rad, the planned trajectory (K >= 1)
    executed_q : (J, n) rad, the measured positions of the motion (J may be 0: not executed)
    scene_shapes : obstacle shapes (viz.snapshot.load_scene_shapes)
    """
    from industrial_motion.model.kinematics import fk_batch

    planned_q = np.atleast_2d(np.asarray(planned_q, float))
    executed_q = np.asarray(executed_q, float).reshape(-1, planned_q.shape[1])
    final_q = executed_q[-1] if len(executed_q) else planned_q[0]
    executed_path = decimate(fk_batch(model, executed_q)[:, :3, 3]) if len(executed_q) >= 2 else None
    planned_path = decimate(fk_batch(model, planned_q)[:, :3, 3])
    posts = support_posts(scene_shapes)
    view = motion_view(model, planned_q, visual=visual, scene_shapes=list(scene_shapes) + posts, ghosts=GHOSTS,
                       planned_path=planned_path, executed_path=executed_path, final_q=final_q, width=width, height=height,
                       executed_color=EXECUTED_PATH_COLOR)
    image = renderer.render(view.scene, view.camera, RenderStyle(supersampling=1))
    image = annotate(image, info, executed_path is not None, bool(posts))
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return write_png(image, path)


__all__ = ["SnapshotInfo", "decimate", "support_posts", "annotate", "render_motion_snapshot", "EXECUTED_PATH_COLOR"]
