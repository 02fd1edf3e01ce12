"""A top view of a scene as a PNG, so a course can be checked by eye before it is run.

:func:`plot_scene` draws, in the world x-y plane [m], a :class:`sim.scene.Scene` (the arm: its
base at the origin, optionally its reach) or a :class:`sim.legged.scenes.LeggedScene` (its start
pose with the heading as an arrow, and the terrain's height field underneath): the obstacles as
filled outlines numbered at their centres (kind and top height in the legend), the goal as
a star labelled with its coordinates, and optionally a planned route. matplotlib is imported
only when a picture is drawn (the Agg canvas, no pyplot state), so importing this module costs
nothing.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from robopfnn.errors import ConfigError
from sim.scene import Obstacle, Scene

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.backend_bases import RendererBase
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.text import Annotation
    from matplotlib.transforms import Bbox

MARGIN_M = 0.3
"""Space between the outermost drawn thing and the edge of the view [m]."""

HEADING_ARROW_M = 0.4
"""Length of the arrow showing a legged robot's start heading [m]."""

FIGSIZE_IN = 7.0
"""Side of the (square) figure [in]."""

DPI = 120
"""Resolution of the PNG [px/in]; the image is ``FIGSIZE_IN * DPI`` pixels a side."""

_OBSTACLE_FACE = (0.75, 0.35, 0.25)  # the obstacles' colour in the MuJoCo scene
_OBSTACLE_EDGE = (0.45, 0.18, 0.12)
_ROUTE = "tab:blue"
_START = "tab:green"
_GOAL = "gold"


def obstacle_top(ob: Obstacle) -> float:
    """Height of the obstacle's highest point above the world origin [m].

    Box: ``z + half-height``; cylinder: ``z + half-height``; sphere: ``z + radius``; capsule
    (vertical): ``z + half-length + radius``.

    Raises:
        ConfigError: an unknown obstacle kind.
    """
    z = ob.pos[2]
    if ob.kind == "box":
        return z + ob.size[2]
    if ob.kind == "cylinder":
        return z + ob.size[1]
    if ob.kind == "sphere":
        return z + ob.size[0]
    if ob.kind == "capsule":
        return z + ob.size[1] + ob.size[0]
    raise ConfigError(f"obstacle kind {ob.kind!r} is not box, cylinder, sphere or capsule")


def obstacle_outline(ob: Obstacle, n: int = 64) -> np.ndarray:
    """The obstacle's outline seen from above, as polygon vertices ``(m, 2)`` [m].

    A box is its rectangle of half-extents ``size[0], size[1]`` turned by ``yaw`` about z; a
    cylinder, sphere or (vertical) capsule is a circle of radius ``size[0]`` (``n`` vertices).

    Raises:
        ConfigError: an unknown obstacle kind.
    """
    cx, cy = ob.pos[0], ob.pos[1]
    if ob.kind == "box":
        hx, hy = ob.size[0], ob.size[1]
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(ob.yaw), math.sin(ob.yaw)
        rot = np.array([[c, -s], [s, c]])
        return np.asarray(local @ rot.T + np.array([cx, cy]))
    if ob.kind in ("cylinder", "sphere", "capsule"):
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        r = ob.size[0]
        return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1)
    raise ConfigError(f"obstacle kind {ob.kind!r} is not box, cylinder, sphere or capsule")


def _check_route(route: np.ndarray) -> np.ndarray:
    """The x-y columns ``(K, 2)`` [m] of a route ``(K, 2)`` or ``(K, 3)``."""
    r = np.asarray(route, dtype=float)
    if r.ndim != 2 or r.shape[1] not in (2, 3) or r.shape[0] < 1:
        raise ConfigError(f"route must be (K, 2) or (K, 3) world points, got shape {r.shape}")
    if not np.all(np.isfinite(r)):
        raise ConfigError("route has non-finite points")
    return np.asarray(r[:, :2])


def _fmt(x: float) -> str:
    """A coordinate [m] to 2 decimals, without a minus sign on zero."""
    s = f"{x:.2f}"
    return "0.00" if s == "-0.00" else s


def _unit(v: np.ndarray) -> np.ndarray:
    """``v`` scaled to length 1 (zero stays zero)."""
    n = float(np.linalg.norm(v))
    return np.asarray(v / n) if n > 1e-12 else np.zeros(2)


def _overlap(a: Bbox, b: Bbox) -> float:
    """Area shared by two display boxes [px²]."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(w, 0.0) * max(h, 0.0)


def _place_label(
    ax: Axes,
    renderer: RendererBase,
    text: str,
    at: tuple[float, float],
    avoid: np.ndarray,
    taken: list[Bbox],
) -> None:
    """Label point ``at`` [m] with ``text`` on whichever of its four diagonals keeps the text
    inside the axes, off the display boxes in ``taken`` (obstacles, earlier labels) and most
    away from the direction ``avoid``; the chosen text's box is added to ``taken``."""
    frame = ax.get_window_extent(renderer)
    best: tuple[float, Annotation, Bbox] | None = None
    for sx, sy in ((1.0, -1.0), (1.0, 1.0), (-1.0, -1.0), (-1.0, 1.0)):
        ann = ax.annotate(
            text,
            at,
            xytext=(10 * sx, 8 * sy),
            textcoords="offset points",
            ha="left" if sx > 0 else "right",
            va="bottom" if sy > 0 else "top",
            fontsize=9,
            bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.75, "lw": 0},
            zorder=7,
        )
        ann.set_in_layout(False)
        box = ann.get_window_extent(renderer)
        area = max(box.width * box.height, 1e-9)
        outside = 1.0 - _overlap(box, frame) / area
        covered = sum(_overlap(box, t) for t in taken) / area
        score = -10.0 * outside - 3.0 * covered - float(np.dot(avoid, (sx, sy)))
        if best is None or score > best[0] + 1e-9:
            if best is not None:
                best[1].remove()
            best = (score, ann, box)
        else:
            ann.remove()
    assert best is not None
    taken.append(best[2])


@dataclass
class _Marks:
    """What the drawing steps collect for the legend, the view limits and the point labels."""

    handles: list[Artist] = field(default_factory=list)
    """Legend entries of start or base, reach, goal and route, in that order."""
    obstacles: list[Artist] = field(default_factory=list)
    """Legend entries of the obstacles, listed after :attr:`handles`."""
    pts: list[np.ndarray] = field(default_factory=list)
    """Everything drawn that the view must hold, as ``(m, 2)`` arrays [m]."""
    labels: list[tuple[str, tuple[float, float], np.ndarray]] = field(default_factory=list)
    """Text, anchor [m] and the direction to keep the text away from, for :func:`_place_label`."""


def _check_args(
    path: str | Path, route: np.ndarray | None, reach_m: float | None
) -> tuple[Path, np.ndarray | None]:
    """``path`` as a :class:`Path` and the route's x-y columns [m] (``None`` without a route),
    once ``path``, ``route`` and ``reach_m`` are found valid."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ConfigError(f"{path}: a scene plot is written as PNG; use a .png suffix")
    if reach_m is not None and not (math.isfinite(reach_m) and reach_m > 0):
        raise ConfigError(f"reach_m must be a positive number of metres, got {reach_m}")
    return path, None if route is None else _check_route(route)


def _draw_terrain(fig: Figure, ax: Axes, terrain: Any) -> None:
    """The terrain's height field as a light grey map under everything, with a colour bar.

    The field reaches far past the course (it fades out at its border): it is background and
    adds nothing to the view limits.
    """
    grid = np.asarray(terrain.grid())
    (tx, ty), th = terrain.centre, float(terrain.half_size)
    im = ax.imshow(
        grid,
        origin="lower",  # row i at y = cy - half + i * cell
        extent=(tx - th, tx + th, ty - th, ty + th),
        cmap="Greys",
        vmin=0.0,
        vmax=max(float(grid.max()), 1e-6),
        alpha=0.45,
        interpolation="bilinear",
        zorder=0,
    )
    # an inset beside the axes keeps the bar as tall as the (square) plot
    cax = ax.inset_axes((1.03, 0.0, 0.035, 1.0))
    fig.colorbar(im, cax=cax, label="terrain height [m]")


def _draw_obstacles(
    ax: Axes,
    obstacles: tuple[Obstacle, ...],
    outlines: list[np.ndarray],
    marks: _Marks,
) -> None:
    """Each obstacle as a filled outline numbered at its centre, with a legend entry giving its
    kind and top height [m]."""
    from matplotlib.patches import Patch, Polygon

    for i, (ob, xy) in enumerate(zip(obstacles, outlines, strict=True)):
        ax.add_patch(
            Polygon(
                xy,
                closed=True,
                facecolor=_OBSTACLE_FACE,
                edgecolor=_OBSTACLE_EDGE,
                alpha=0.85,
                linewidth=1.2,
                zorder=2,
            )
        )
        ax.text(
            ob.pos[0],
            ob.pos[1],
            str(i),
            ha="center",
            va="center",
            fontsize=8,
            fontweight="bold",
            bbox={"boxstyle": "round,pad=0.12", "facecolor": "white", "alpha": 0.7, "lw": 0},
            zorder=8,
        )
        marks.pts.append(xy)
        marks.obstacles.append(
            Patch(
                facecolor=_OBSTACLE_FACE,
                edgecolor=_OBSTACLE_EDGE,
                label=f"obstacle {i}: {ob.kind}, top {obstacle_top(ob):.2f} m",
            )
        )


def _draw_route(ax: Axes, route_xy: np.ndarray, marks: _Marks) -> Artist:
    """The route as a blue line; returns its legend entry (listed after the goal's)."""
    (line,) = ax.plot(
        route_xy[:, 0], route_xy[:, 1], color=_ROUTE, linewidth=2.0, label="route", zorder=3
    )
    marks.pts.append(route_xy)
    return line


def _draw_start(
    ax: Axes,
    start: tuple[float, float, float],
    toward: np.ndarray,
    marks: _Marks,
) -> None:
    """A legged robot's start pose: a green dot with an arrow of :data:`HEADING_ARROW_M` along
    its yaw; its label keeps off the heading and off ``toward`` [m], where the course goes."""
    sx, sy, syaw = (float(v) for v in start)
    tip = (sx + HEADING_ARROW_M * math.cos(syaw), sy + HEADING_ARROW_M * math.sin(syaw))
    ax.annotate(
        "",
        xy=tip,
        xytext=(sx, sy),
        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 2.0, "mutation_scale": 18},
        zorder=5,
    )
    (start_h,) = ax.plot(
        [sx],
        [sy],
        linestyle="none",
        marker="o",
        markersize=11,
        markerfacecolor=_START,
        markeredgecolor="black",
        label="start (arrow: heading)",
        zorder=5,
    )
    heading = np.array([math.cos(syaw), math.sin(syaw)])
    marks.labels.append(("start", (sx, sy), heading + _unit(toward - (sx, sy))))
    marks.handles.append(start_h)
    marks.pts.append(np.array([[sx, sy], tip]))


def _draw_base(ax: Axes, goal_xy: np.ndarray, reach_m: float | None, marks: _Marks) -> None:
    """The arm's base as a grey square at the origin (its label kept off the goal's side) and,
    if ``reach_m`` [m] is given, its reach as a dashed circle about it."""
    from matplotlib.patches import Circle

    (base_h,) = ax.plot(
        [0.0],
        [0.0],
        linestyle="none",
        marker="s",
        markersize=10,
        markerfacecolor="dimgray",
        markeredgecolor="black",
        label="base",
        zorder=5,
    )
    marks.labels.append(("base", (0.0, 0.0), _unit(goal_xy)))
    marks.handles.append(base_h)
    marks.pts.append(np.zeros((1, 2)))
    if reach_m is None:
        return
    reach = Circle(
        (0.0, 0.0),
        reach_m,
        fill=False,
        linestyle="--",
        edgecolor="dimgray",
        linewidth=1.2,
        label=f"reach ({reach_m:.2f} m)",
        zorder=1,
    )
    ax.add_patch(reach)
    marks.handles.append(reach)
    marks.pts.append(np.array([[-reach_m, -reach_m], [reach_m, reach_m]]))


def _draw_goal(
    ax: Axes, goal: tuple[float, float, float], text: str, before: np.ndarray, marks: _Marks
) -> None:
    """The goal as a gold star labelled ``text``, the label kept off the side of ``before`` [m]
    (where the course comes from)."""
    gx, gy, _ = goal
    (goal_h,) = ax.plot(
        [gx],
        [gy],
        linestyle="none",
        marker="*",
        markersize=18,
        markerfacecolor=_GOAL,
        markeredgecolor="black",
        label="goal",
        zorder=6,
    )
    marks.labels.append((text, (gx, gy), _unit(before - np.array([gx, gy]))))
    marks.handles.append(goal_h)
    marks.pts.append(np.array([[gx, gy]]))


def _set_view(ax: Axes, pts: list[np.ndarray]) -> None:
    """The smallest square view holding all of ``pts`` [m] with :data:`MARGIN_M` to spare."""
    allp = np.concatenate(pts, axis=0)
    lo, hi = allp.min(axis=0) - MARGIN_M, allp.max(axis=0) + MARGIN_M
    mid, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())  # a square view fills the figure
    ax.set_xlim(float(mid[0]) - half, float(mid[0]) + half)
    ax.set_ylim(float(mid[1]) - half, float(mid[1]) + half)
    ax.set_aspect("equal", adjustable="box")


def _style_axes(ax: Axes, scene: Scene, title: str | None) -> None:
    """Grid, axis labels [m] and the title (default ``"<robot> scene (seed <seed>)"``)."""
    ax.grid(True, alpha=0.35, zorder=0)
    ax.set_axisbelow(True)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    seed = f" (seed {scene.seed})" if scene.seed is not None else ""
    ax.set_title(title if title is not None else f"{scene.robot} scene{seed}")


def _place_labels(
    fig: Figure,
    canvas: FigureCanvasAgg,
    ax: Axes,
    outlines: list[np.ndarray],
    labels: list[tuple[str, tuple[float, float], np.ndarray]],
) -> None:
    """Put the point labels where they fit, off the obstacles' boxes and each other; this needs
    the final layout, so it comes after everything else is drawn."""
    from matplotlib.transforms import Bbox

    fig.draw_without_rendering()
    renderer = canvas.get_renderer()
    taken = [ax.transData.transform_bbox(Bbox(np.stack([xy.min(0), xy.max(0)]))) for xy in outlines]
    for text, at, avoid in labels:
        _place_label(ax, renderer, text, at, avoid, taken)


def _save_png(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` atomically (a temporary file in the same folder, then renamed),
    creating parent folders."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")  # same folder: rename is atomic
    try:
        fig.savefig(tmp, format="png", dpi=DPI)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _draw_layers(
    fig: Figure,
    ax: Axes,
    scene: Scene,
    outlines: list[np.ndarray],
    route_xy: np.ndarray | None,
    reach_m: float | None,
) -> _Marks:
    """Everything in the scene, bottom up: terrain, obstacles, route, start or base (and reach),
    goal; returns what was collected for the legend, the view and the labels."""
    marks = _Marks()
    gx, gy, gz = (float(v) for v in scene.goal)
    goal_xy = np.array([gx, gy])
    terrain = getattr(scene, "terrain", None)
    if terrain is not None:
        _draw_terrain(fig, ax, terrain)
    _draw_obstacles(ax, scene.obstacles, outlines, marks)
    route_h = None if route_xy is None else _draw_route(ax, route_xy, marks)
    start = getattr(scene, "start", None)
    if start is not None:
        toward = goal_xy if route_xy is None else route_xy[min(1, len(route_xy) - 1)]
        _draw_start(ax, start, toward, marks)
        start_xy = np.array([float(start[0]), float(start[1])])
        goal_text = f"goal ({_fmt(gx)}, {_fmt(gy)}) m"
    else:
        _draw_base(ax, goal_xy, reach_m, marks)
        start_xy = np.zeros(2)
        goal_text = f"goal ({_fmt(gx)}, {_fmt(gy)}) m\nz = {_fmt(gz)} m"
    before = route_xy[-2] if route_xy is not None and len(route_xy) > 1 else start_xy
    _draw_goal(ax, (gx, gy, gz), goal_text, before, marks)
    if route_h is not None:
        marks.handles.append(route_h)
    return marks


def plot_scene(
    scene: Scene,
    path: str | Path,
    *,
    route: np.ndarray | None = None,
    reach_m: float | None = None,
    title: str | None = None,
) -> Path:
    """Draw ``scene`` from above and save it as a PNG.

    Both axes are world metres (equal aspect, gridded). Obstacles are filled outlines
    (:func:`obstacle_outline`) numbered at their centres, the legend giving each one's kind and
    top height (:func:`obstacle_top`) [m]; labels of start, base and goal are put where they
    stay inside the view and off the obstacles;
    the goal is a star labelled with its x, y [m] (and, for the arm, its height z [m]). A legged
    scene (one with a ``start`` attribute, :class:`sim.legged.scenes.LeggedScene`) shows its start
    as a dot with an arrow of :data:`HEADING_ARROW_M` along the start yaw, and its terrain, if
    any, as a light height map with a colour bar; otherwise (the arm) the base is a square at the
    origin and ``reach_m`` a dashed circle about it. The view is the smallest square that holds
    everything drawn with :data:`MARGIN_M` [m] to spare, except the terrain, which reaches far
    past the course and is cut at the view's edge.

    Args:
        scene: The scene (:class:`sim.scene.Scene` or a subclass).
        path: Output file; must end in ``.png``; parent folders are created. Written atomically
            (a temporary file in the same folder, then renamed).
        route: Optional route ``(K, 2)`` or ``(K, 3)`` of world points [m], drawn as a blue line
            (only x and y are used).
        reach_m: The arm's reach about its base [m], drawn as a dashed circle; ignored for a
            legged scene.
        title: Figure title; default ``"<robot> scene (seed <seed>)"``.

    Returns:
        The path written.

    Raises:
        ConfigError: ``path`` is not a ``.png``, ``route`` has a wrong shape, ``reach_m`` is not
            positive, or an obstacle has an unknown kind.
    """
    path, route_xy = _check_args(path, route, reach_m)
    outlines = [obstacle_outline(ob) for ob in scene.obstacles]  # refuses an unknown kind

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(FIGSIZE_IN, FIGSIZE_IN), dpi=DPI, layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    marks = _draw_layers(fig, ax, scene, outlines, route_xy, reach_m)
    _set_view(ax, marks.pts)
    _style_axes(ax, scene, title)
    legend = marks.handles + marks.obstacles
    fig.legend(handles=legend, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    _place_labels(fig, canvas, ax, outlines, marks.labels)
    _save_png(fig, path)
    return path
