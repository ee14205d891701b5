"""The pybullet world and ray sensing: rays against analytic geometry, culling, contacts, clients."""

from __future__ import annotations

import numpy as np
import pytest

from ewf_env import parallel_env
from ewf_env.core.scenario import load_scenario
from ewf_env.core.sensing import exact_threats, ray_threats
from ewf_env.core.world import BulletWorld

PAPER = load_scenario("paper")
ANGLES = 2 * np.pi * np.arange(PAPER.n_rays) / PAPER.n_rays
LENGTH = PAPER.rays_reach


@pytest.fixture
def world():
    w = BulletWorld()
    w.build(5, PAPER.uav_radius, PAPER.altitude, PAPER.obstacles)
    yield w
    w.close()


def analytic_rays(pos: np.ndarray, obstacles: np.ndarray, angles: np.ndarray, length: float) -> np.ndarray:
    """Ray-circle intersection distances (N, R) for rays starting outside every circle."""
    out = np.full((pos.shape[0], angles.size), length)
    u = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for x, y, r in obstacles:
        f = pos - [x, y]  # (N, 2)
        b = f @ u.T  # (N, R)
        c = np.sum(f**2, axis=1)[:, None] - r * r
        disc = b * b - c
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        ok = (disc >= 0) & (t >= 0) & (t <= length)
        out = np.where(ok, np.minimum(out, t), out)
    return out


def random_outside(rng, n, obstacles, margin=1.0):
    pts = []
    while len(pts) < n:
        p = rng.uniform([-50, -150], [550, 150])
        if np.all(np.hypot(*(obstacles[:, :2] - p).T) > obstacles[:, 2] + margin):
            pts.append(p)
    return np.array(pts)


def test_rays_match_analytic_circles(world):
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(20):
        pos = random_outside(rng, 5, PAPER.obstacles)
        world.push_uavs(pos, np.ones(5, bool))
        dist, hit, normal = world.cast_rays(pos, np.ones(5, bool), ANGLES, LENGTH)
        ref = analytic_rays(pos, PAPER.obstacles, ANGLES, LENGTH)
        grazing = np.abs(dist - ref) > 0.01
        # capsules are exact circles at flight altitude; only near-tangent rays may disagree
        assert grazing.mean() < 0.01
        if (hit >= 0).any():
            assert np.median(np.abs(dist - ref)[hit >= 0]) < 1e-3
        assert np.all((hit >= 0) == (dist < LENGTH))
        assert np.allclose(np.linalg.norm(normal[hit >= 0], axis=1), 1.0, atol=1e-3)
        hits += int((hit >= 0).sum())
    assert hits > 100  # the comparison is not vacuous


def test_ray_culling_changes_no_reading(world):
    full = BulletWorld(cull_rays=False)
    full.build(5, PAPER.uav_radius, PAPER.altitude, PAPER.obstacles)
    rng = np.random.default_rng(1)
    alive = np.array([True, True, False, True, True])
    try:
        for _ in range(50):
            pos = random_outside(rng, 5, PAPER.obstacles, margin=-5.0)  # some start inside obstacles
            for w in (world, full):
                w.push_uavs(pos, alive)
            a = world.cast_rays(pos, alive, ANGLES, LENGTH)
            b = full.cast_rays(pos, alive, ANGLES, LENGTH)
            for x, y in zip(a, b):
                assert np.array_equal(x[alive], y[alive])
    finally:
        full.close()


@pytest.mark.parametrize("obstacle", range(PAPER.n_obstacles))
def test_no_obstacle_is_missed_inside_its_sensing_range(obstacle):
    """Default 32 rays: every paper obstacle whose surface is within sensing range is hit by at
    least two rays from any position (alone in the world: a nearer obstacle may hide it)."""
    world = BulletWorld()
    world.build(5, PAPER.uav_radius, PAPER.altitude, PAPER.obstacles[obstacle : obstacle + 1])
    obstacle_index = 0
    x, y, r = PAPER.obstacles[obstacle]
    ang = np.linspace(0, 2 * np.pi, 97, endpoint=False)
    for surface in (0.5, 10.0, 40.0, 79.0, 79.99):
        pos = np.stack([x + (r + surface) * np.cos(ang), y + (r + surface) * np.sin(ang)], axis=1)
        for chunk in np.array_split(pos, 20):
            pts = np.zeros((5, 2)) + chunk[0]
            pts[: len(chunk)] = chunk[:5]
            dist, hit, _ = world.cast_rays(pts, np.ones(5, bool), ANGLES, LENGTH)
            assert np.all((hit == obstacle_index).sum(axis=1) >= 2)
    world.close()


def test_fitted_threat_is_the_exact_nearest_point(world):
    rng = np.random.default_rng(2)
    compared = 0
    for _ in range(20):
        pos = random_outside(rng, 5, PAPER.obstacles)
        dist, hit, normal = world.cast_rays(pos, np.ones(5, bool), ANGLES, LENGTH)
        fit, fit_mask = ray_threats(pos, ANGLES, dist, hit, normal, 4, "fit")
        exact, exact_mask = exact_threats(pos, PAPER.obstacles, np.ones(5, bool), LENGTH - 20.0, 4)
        both = fit_mask & exact_mask
        # sorted nearest first in both; compare per UAV where both see the same obstacles
        for i in range(5):
            if fit_mask[i].sum() == exact_mask[i].sum() and both[i].any():
                assert np.abs(fit[i][both[i]] - exact[i][both[i]]).max() < 1e-3
                compared += 1
    assert compared >= 20


def test_nearest_hit_estimate_is_on_a_ray(world):
    pos = np.array([[20.0, 2.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    dist, hit, normal = world.cast_rays(pos, np.ones(5, bool), ANGLES, LENGTH)
    rel, mask = ray_threats(pos, ANGLES, dist, hit, normal, 4, "nearest_hit")
    assert mask[0, 0] and rel[0, 0, 1] == pytest.approx(0.0, abs=1e-9)  # ray 0 points along +x
    rel, mask = ray_threats(pos, ANGLES, dist, hit, normal, 4, "fit")
    assert rel[0, 0, 1] < -0.5  # the fit sees that the UAV is 2 m off the obstacle's axis


def test_contacts_need_touching(world):
    x, y, r = PAPER.obstacles[0]
    pos = np.array([[x - r - 0.5, y], [x - r - 1.5, y + 30], [-200, 0], [-200, 1.5], [-300, 0]])
    world.push_uavs(pos, np.ones(5, bool))
    uu, uo = world.contacts(5)
    assert uo[0, 0] and not uo[1].any()
    assert uu[2, 3] and uu[3, 2] and not uu[4].any() and not uu[0].any()
    world.push_uavs(pos, np.array([True, True, False, True, True]))  # a parked UAV touches nothing
    uu, uo = world.contacts(5)
    assert not uu.any()


def test_numpy_distances_agree_with_get_closest_points(world):
    env = parallel_env("paper")
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    pos = random_outside(rng, 5, PAPER.obstacles, margin=2.0)
    world.push_uavs(pos, np.ones(5, bool))
    env.core.kin.position[0] = pos
    env.core.perceive()

    pb = world.closest_points(pos) + PAPER.uav_radius  # pybullet measures sphere surface to surface
    assert np.abs(pb - env.field.true_obstacle_distances).max() < 1e-4
    env.close()


def test_one_client_per_env_closed_by_close():
    a, b = parallel_env("paper"), parallel_env("paper")
    a.reset(seed=0)
    b.reset(seed=0)
    assert a.core.world.client._client != b.core.world.client._client
    a.close()
    assert a.core.world._client is None
    b.step({ag: np.zeros(2, np.float32) for ag in b.agents})  # b is unaffected
    b.close()


def test_reset_reuses_bodies_when_geometry_is_unchanged():
    env = parallel_env("paper")
    env.reset(seed=0)
    ids = list(env.core.world.obstacle_ids)
    env.reset(seed=1)
    assert env.core.world.obstacle_ids == ids
    env.close()


def test_rgb_frame_shows_obstacles():
    env = parallel_env("paper", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(100):
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    frame = env.render()
    env.close()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    grey = np.all(np.abs(frame.astype(int) - frame[..., :1]) < 8, axis=2) & (frame[..., 0] < 150)
    assert grey.mean() > 0.005  # the cylinders are drawn
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # and the overlays


def test_visual_shapes_come_with_the_first_camera_image_and_change_no_flight():
    # bodies are built without visual shapes; the first camera image rebuilds the layers with
    # them (UAVs placed as last pushed), which must leave rays, contacts and so every step alone
    seen, blind = parallel_env("paper", render_mode="rgb_array"), parallel_env("paper")
    zero = np.zeros(2, np.float32)
    for env in (seen, blind):
        env.reset(seed=3)
    assert not seen.core.world.visuals
    frame = None
    for t in range(1200):
        if t % 300 == 150:
            frame = seen.render()
        a = {k: zero for k in seen.agents}
        o1, r1, *_ = seen.step(a)
        o2, r2, *_ = blind.step({k: zero for k in blind.agents})
        assert o1.keys() == o2.keys() and all(np.array_equal(o1[k], o2[k]) for k in o1), t
        assert r1 == r2, t
        if not seen.agents:
            break
    assert seen.core.world.visuals and not blind.core.world.visuals
    assert np.array_equal(seen.field.ray_distances, blind.field.ray_distances)
    grey = np.all(np.abs(frame.astype(int) - 115) < 20, axis=2)  # the obstacles' rgba 0.45 grey, shaded
    assert grey.any()
    seen.close()
    blind.close()


THREADS = """
import threading, numpy as np
from ewf_env import parallel_env
from ewf_env.suite import suite_scenario

def fly(seed, out):
    for k in range(3):  # each thread builds, flies and closes envs while the others do
        env = parallel_env(suite_scenario("open", 95_000 + seed), max_cycles=40)
        env.reset(seed=seed)
        zero = np.zeros(2, np.float32)
        while env.agents:
            env.step({a: zero for a in env.agents})
        out[seed, k] = (env.field.position.copy(), env.field.t)
        env.close()

def talk():
    for i in range(3000):
        print(f"line {i}", flush=i % 7 == 0)

together, alone = {}, {}
threads = [threading.Thread(target=fly, args=(s, together)) for s in range(8)] + [threading.Thread(target=talk)]
for t in threads:
    t.start()
for t in threads:
    t.join()
for s in range(8):
    fly(s, alone)
assert all(np.array_equal(together[key][0], alone[key][0]) and together[key][1] == alone[key][1] for key in alone)
print("visible")
"""


def test_threads_building_envs_lose_no_output_and_fly_as_one_thread():
    # 8 threads building 24 envs while a ninth prints 3,000 lines, stdout a pipe (not a terminal):
    # every line arrives, no pybullet banner, and every flight is the one-thread flight
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", THREADS], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert sorted(line for line in lines if line.startswith("line ")) == sorted(f"line {i}" for i in range(3000))
    assert lines[-1] == "visible" and len(lines) == 3001, [line for line in lines if not line.startswith("line ")]
