"""The floor route against analytic shortest paths, and its commands in closed loop."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from robopfnn.errors import ConfigError
from sim.legged.route import FloorRoute, RouteConfig, obstacle_footprint
from sim.legged.scenes import LeggedScene, compile_legged_scene, legged_scene_from_seed
from sim.scene import Obstacle, Scene

HALF_WIDTH = 0.10
MARGIN = 0.05
GROW = HALF_WIDTH + MARGIN


def scene(*obstacles: Obstacle, goal: tuple[float, float] = (2.0, 0.0)) -> Scene:
    return Scene("quadruped", tuple(obstacles), (goal[0], goal[1], 0.0), ())


def polyline_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def test_no_obstacle_is_a_straight_line() -> None:
    r = FloorRoute(scene(), HALF_WIDTH, MARGIN)
    pts, length = r.route(np.array([-1.0, 0.5]))
    np.testing.assert_allclose(pts, [[-1.0, 0.5], [2.0, 0.0]])
    assert length == pytest.approx(math.hypot(3.0, 0.5))
    # facing the goal: full speed, no turn; samples straight ahead, facing ahead
    yaw = math.atan2(-0.5, 3.0)
    v, w = r.velocity_command(np.array([-1.0, 0.5, yaw]))
    assert v == pytest.approx(0.25) and w == pytest.approx(0.0, abs=1e-12)
    pos, dirs = r.future(np.array([-1.0, 0.5, yaw]), 5, 0.2, 0.25)
    np.testing.assert_allclose(pos, np.stack([0.05 * np.arange(1, 6), np.zeros(5)], 1), atol=1e-12)
    np.testing.assert_allclose(dirs, np.tile([1.0, 0.0], (5, 1)), atol=1e-12)


def test_circle_between_gives_the_analytic_detour() -> None:
    # start and goal at distance d either side of a disk grown to R: two tangents and an arc
    radius, d = 0.3, 2.0
    r = FloorRoute(
        scene(Obstacle("cylinder", (0.0, 0.0, 0.2), (radius, 0.2, 0.0))), HALF_WIDTH, MARGIN
    )
    big = radius + GROW
    expected = 2 * math.sqrt(d * d - big * big) + big * (math.pi - 2 * math.acos(big / d))
    assert r.length(np.array([-d, 0.0])) == pytest.approx(expected, rel=2e-3)


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_box_between_gives_the_analytic_detour(yaw: float) -> None:
    # the route hugs a rounded corner: tangent, arc, the grown top side, arc, tangent
    hx, hy = 0.3, 0.5
    c, s = math.cos(yaw), math.sin(yaw)
    u = np.array([c, s])  # start and goal on the box's own x axis
    ob = Obstacle("box", (0.0, 0.0, 0.2), (hx, hy, 0.2), yaw)
    r = FloorRoute(scene(ob, goal=tuple(2.0 * u)), HALF_WIDTH, MARGIN)
    corner = np.array([-hx, hy])
    start = np.array([-2.0, 0.0])
    sc = float(np.linalg.norm(corner - start))
    tangent = math.sqrt(sc * sc - GROW * GROW)
    turn = math.atan2(corner[1] - start[1], corner[0] - start[0]) + math.asin(GROW / sc)
    expected = 2 * (tangent + GROW * turn) + 2 * hx
    assert r.length(-2.0 * u) == pytest.approx(expected, rel=2e-3)


def _assert_outside(route: FloorRoute, pts: np.ndarray, tol: float = 1e-6) -> None:
    s = np.linspace(0.0, 1.0, 200)
    dense = np.concatenate([a + s[:, None] * (b - a) for a, b in itertools.pairwise(pts)])
    for fp in route.footprints:
        assert fp.distance(dense).min() >= route.inflate - tol


@pytest.mark.parametrize("seed", range(6))
def test_routes_of_random_scenes_never_enter_a_grown_footprint(seed: int) -> None:
    sc = legged_scene_from_seed("quadruped", seed)
    r = FloorRoute(sc, HALF_WIDTH, MARGIN)
    rng = np.random.default_rng(seed)
    starts = [sc.start_xy] + [rng.uniform(-3, 3, 2) for _ in range(20)]
    for p in starts:
        if any(fp.distance(p) < r.inflate for fp in r.footprints):
            continue
        pts, length = r.route(p)
        assert math.isfinite(length)
        assert polyline_length(pts) == pytest.approx(length)
        np.testing.assert_allclose(pts[-1], sc.goal_xy)
        _assert_outside(r, pts)
    # the first obstacle always blocks the straight line: the route is a detour
    assert r.length(sc.start_xy) > np.linalg.norm(sc.goal_xy - sc.start_xy) + 1e-3


def test_a_point_inside_a_grown_footprint_leaves_it_first() -> None:
    ob = Obstacle("box", (0.0, 0.0, 0.2), (0.3, 0.3, 0.2), 0.0)
    r = FloorRoute(scene(ob), HALF_WIDTH, MARGIN)
    pts, length = r.route(np.array([-0.35, 0.05]))  # 0.05 m deep in the grown -x side
    assert math.isfinite(length)
    assert pts[1][0] == pytest.approx(-0.3 - GROW, abs=1e-5)  # straight out through that side
    _assert_outside(r, pts[1:])


def test_goal_inside_a_grown_footprint_is_refused() -> None:
    ob = Obstacle("cylinder", (2.0, 0.1, 0.2), (0.1, 0.2, 0.0))
    with pytest.raises(ConfigError, match="no route can reach it"):
        FloorRoute(scene(ob), HALF_WIDTH, MARGIN)


def test_enclosed_goal_has_no_route() -> None:
    walls = tuple(
        Obstacle("box", (2.0 + 0.6 * math.cos(a), 0.6 * math.sin(a), 0.2), (0.2, 0.45, 0.2), a)
        for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)
    )
    r = FloorRoute(scene(*walls), HALF_WIDTH, MARGIN)
    assert r.length(np.array([-1.0, 0.0])) == math.inf


def test_compiled_model_gives_the_same_route_as_the_scene() -> None:
    sc = legged_scene_from_seed("quadruped", 3)
    model = compile_legged_scene(sc)
    a, b = FloorRoute(sc, HALF_WIDTH, MARGIN), FloorRoute(model, HALF_WIDTH, MARGIN)
    for p in ([0.0, 0.0], [1.0, -0.5], [-1.0, 1.5]):
        assert b.length(np.array(p)) == pytest.approx(a.length(np.array(p)), abs=1e-6)


def test_path_is_cut_at_the_length_asked() -> None:
    r = FloorRoute(
        scene(Obstacle("cylinder", (0.0, 0.0, 0.2), (0.3, 0.2, 0.0))), HALF_WIDTH, MARGIN
    )
    p = np.array([-2.0, 0.0])
    for length in (0.1, 1.0, 2.5):
        assert polyline_length(r.path(p, length)) == pytest.approx(length)
    np.testing.assert_allclose(r.path(p, 100.0)[-1], [2.0, 0.0])


def test_command_limits_turns_and_goal_slowdown() -> None:
    cfg = RouteConfig()
    r = FloorRoute(scene(), HALF_WIDTH, MARGIN, config=cfg)
    v, w = r.velocity_command(np.array([0.0, 0.0, math.pi]))  # goal right behind
    assert v == 0.0 and abs(w) == pytest.approx(cfg.max_yaw_rate)
    v45, w45 = r.velocity_command(np.array([0.0, 0.0, math.pi / 4]))  # goal 45 deg right
    assert v45 == pytest.approx(cfg.max_speed / 2) and w45 == pytest.approx(-cfg.max_yaw_rate)
    near = [r.velocity_command(np.array([2.0 - d, 0.0, 0.0]))[0] for d in (0.4, 0.2, 0.1)]
    assert near[0] > near[1] > near[2] > 0
    assert r.velocity_command(np.array([1.99, 0.0, 0.0])) == (0.0, 0.0)


@pytest.mark.parametrize("seed", [0, 7, 1_000_001])
def test_unicycle_following_the_commands_reaches_the_goal_clear(seed: int) -> None:
    sc: LeggedScene = legged_scene_from_seed("quadruped", seed)
    r = FloorRoute(sc, HALF_WIDTH, MARGIN)
    x, y, yaw = sc.start
    dt, closest = 0.02, math.inf
    for _ in range(int(120 / dt)):
        v, w = r.velocity_command(np.array([x, y, yaw]))
        if v == 0.0 and w == 0.0:
            break
        x, y, yaw = x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw + w * dt
        p = np.array([x, y])
        closest = min(closest, min(float(fp.distance(p)) for fp in r.footprints))
    assert math.hypot(x - sc.goal[0], y - sc.goal[1]) < 0.05
    assert closest > HALF_WIDTH  # corners may be cut into the margin, never deeper


def _sat_clear(a: np.ndarray, b: np.ndarray, poly: np.ndarray, eps: float = 1e-6) -> bool:
    """Segment a-b stays out of the convex polygon's interior (separating axes, plain loops:
    an independent check of the route's clipping)."""
    axes = [(poly[(i + 1) % len(poly)] - poly[i]) for i in range(len(poly))] + [b - a]
    for e in axes:
        n = np.array([e[1], -e[0]])
        if np.linalg.norm(n) < 1e-15:
            continue
        pp = poly @ n
        sp = np.array([a @ n, b @ n])
        tol = eps * np.linalg.norm(n)
        if sp.max() <= pp.min() + tol or sp.min() >= pp.max() - tol:
            return True
    return False


def _brute_force_length(r: FloorRoute, q: np.ndarray) -> float:
    """Shortest path from q to the goal over every polygon corner (no tangent pruning),
    Dijkstra by hand."""
    import heapq

    polys = r.polygons
    nodes = [q, r.goal] + [
        v for poly in polys for v in poly
        if not any(fp.distance(v) < r.inflate - 1e-9 for fp in r.footprints)
    ]
    n = len(nodes)
    best = [math.inf] * n
    best[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if d > best[i]:
            continue
        if i == 1:
            return d
        for j in range(n):
            if j == i:
                continue
            if all(_sat_clear(nodes[i], nodes[j], poly) for poly in polys):
                nd = d + float(np.linalg.norm(nodes[j] - nodes[i]))
                if nd < best[j] - 1e-12:
                    best[j] = nd
                    heapq.heappush(heap, (nd, j))
    return math.inf


@pytest.mark.parametrize("seed", [11, 1000003])
def test_query_equals_brute_force_shortest_path(seed: int) -> None:
    """The per-query fast path (tangent corners, one clipping pass from precomputed
    products) gives the length of an unpruned search over every corner."""
    sc = legged_scene_from_seed("quadruped", seed)
    r = FloorRoute(sc, HALF_WIDTH, MARGIN, config=RouteConfig(segments=8))
    rng = np.random.default_rng(seed)
    checked = 0
    for p in rng.uniform(-3, 3, (40, 2)):
        if any(fp.distance(p) < r.inflate + 1e-3 for fp in r.footprints):
            continue
        want = _brute_force_length(r, p)
        got = r.length(p)
        if math.isinf(want):
            assert math.isinf(got)
        else:
            assert got == pytest.approx(want, abs=1e-6)
        checked += 1
    assert checked >= 20


def test_footprint_outline_of_each_kind() -> None:
    box = obstacle_footprint(Obstacle("box", (1.0, 0.0, 0.1), (0.2, 0.1, 0.1), math.pi / 2))
    assert float(box.distance(np.array([1.0, 0.5]))) == pytest.approx(0.3)  # long side along y
    cyl = obstacle_footprint(Obstacle("cylinder", (0.0, 1.0, 0.1), (0.2, 0.1, 0.0)))
    assert float(cyl.distance(np.array([0.0, 0.0]))) == pytest.approx(0.8)
    for fp in (box, cyl):
        poly = fp.polygon(GROW)
        # the polygon contains the grown outline: its vertices lie at or beyond it
        assert fp.distance(poly).min() >= GROW - 1e-12
