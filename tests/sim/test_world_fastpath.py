"""The fast paths agree with the straightforward computations they replace: the body-frame
cast with the world-frame cast and pymunk's queries (incidence included), the table-driven
camera with a per-pixel rendering of the same hits."""

from __future__ import annotations

import math

import numpy as np

from sim_backend.arena import load_arena
from sim_backend.camera import SHADES, CameraRenderer
from sim_backend.raycast import RayHits
from sim_backend.world import World
from tests.sim.helpers import arena, open_room


def _poses(world: World, n: int, seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = world.arena.bounds()
    return [(float(rng.uniform(xmin + 40, xmax - 40)), float(rng.uniform(ymin + 40, ymax - 40)),
             float(rng.uniform(-math.pi, math.pi))) for _ in range(n)]


def test_body_frame_cast_matches_world_frame_and_pymunk() -> None:
    for name in ("efsm", "e2"):
        world = World(load_arena(name), seed=0)
        for pose in _poses(world, 20, 3):
            fast = world._fan_cast(*pose)
            rays = world._all_rays.in_world(*pose)
            for other in (world.geometry.cast(*rays), world.pymunk_caster(*rays)):
                assert np.allclose(fast.t, other.t, rtol=1e-9, atol=1e-9)
                assert np.array_equal(fast.hits_object, other.hits_object)
                cam = world._camera_part  # the camera's walls: distance, index, shading
                assert np.allclose(fast.wall_t[cam], other.wall_t[cam], rtol=1e-9, atol=1e-9)
                assert np.array_equal(fast.wall_index[cam], other.wall_index[cam])
                assert np.allclose(fast.wall_incidence[cam], other.wall_incidence[cam],
                                   atol=1e-9)
            assert np.all((fast.wall_incidence >= 0.0) & (fast.wall_incidence <= 1.0 + 1e-12))


def test_a_ray_that_hits_nothing_reports_inf_and_minus_one() -> None:
    world = World(load_arena("efsm"), seed=0)
    # from outside the room (x in 0..1500), rays heading to −x leave; the others hit
    pose = (-500.0, 500.0, math.pi)
    hits = world._fan_cast(*pose)
    dx = world._all_rays.in_world(*pose)[2]
    away, into = dx < 0.0, dx > 0.5  # the rear sensors look into the room
    assert 20 < away.sum() < len(away) and into.any()
    assert np.all(np.isinf(hits.wall_t[away])) and np.all(hits.wall_index[away] == -1)
    assert np.all(np.isinf(hits.object_t[away])) and np.all(hits.object_index[away] == -1)
    assert np.all(hits.wall_incidence[away] == 0.0)
    assert np.all(np.isfinite(hits.wall_t[into])) and np.all(hits.wall_index[into] >= 0)


def _per_pixel(r: CameraRenderer, hits: RayHits) -> np.ndarray:
    """The camera's geometry pixel by pixel, without noise (the module docstring's model)."""
    h, w = r.height, r.width
    rows = (np.arange(h) + 0.5)[:, None]
    half, f = h / 2.0, r.focal
    inv_z = 1.0 / np.maximum(hits.wall_t * r.cos_col, 1e-6)
    wall = rows >= half - f * r.wall_top * inv_z
    floor = rows >= half + f * r.mount * inv_z
    shade = (hits.wall_incidence * (SHADES - 1)).astype(int)
    out = np.empty((h, w, 3), dtype=np.uint8)
    pal = r.palette.reshape(4, w, 4)[:, 0, :3]  # background, floor rows of the palette
    out[:] = pal[0]
    wall_rgb = r.wall_shades32.view(np.uint8).reshape(-1, 4)[shade, :3]  # (W, 3)
    out[wall] = np.broadcast_to(wall_rgb[None], (h, w, 3))[wall]
    out[floor] = pal[1]
    idx = np.maximum(hits.object_index, 0)
    inv_zo = 1.0 / np.maximum(hits.object_t * r.cos_col, 1e-6)
    obj = ((rows >= half - f * r.object_top[idx] * inv_zo)
           & (rows < half + f * r.mount * inv_zo) & hits.hits_object)
    obj_rgb = r.object_colours32.view(np.uint8).reshape(-1, 4)[idx, :3]
    out[obj] = np.broadcast_to(obj_rgb[None], (h, w, 3))[obj]
    return out


def test_table_camera_equals_per_pixel_rendering() -> None:
    world = World(load_arena("efsm"), seed=0)
    renderer = world.renderer
    renderer.noise = None  # compare geometry and colours exactly
    seen_object = 0
    poses = _poses(world, 40, 7)
    for obj in world.arena.objects:  # and close up to each landmark
        poses += [(obj.x - d, obj.y, 0.0) for d in (60.0, 150.0, 340.0)]
    for pose in poses:
        world.set_pose(*pose)
        hits = world._cast().part(world._camera_part)
        frame = world.camera()
        assert np.array_equal(frame, _per_pixel(renderer, hits))
        seen_object += bool(hits.hits_object.any())
    assert seen_object >= 9  # the object overlay was exercised


def test_uniform_reflectivity_folded_into_the_mean_reads_as_the_per_ray_lookup() -> None:
    """Walls and a post all of reflectivity 0.6: the folded mean gives the per-ray product."""
    post = {"id": 1, "x": 90.0, "y": 0.0, "radius": 20.0, "height": 60.0, "colour": "red",
            "reflectivity": 0.6}
    room = arena([(-150, -150, 150, -150), (150, -150, 150, 150), (150, 150, -150, 150),
                  (-150, 150, -150, -150)], [post])
    room = room.model_copy(update={"walls": [w.model_copy(update={"reflectivity": 0.6})
                                             for w in room.walls]})
    world = World(room, seed=0)
    assert world._ir_mean_uniform is not None
    readings = []
    for pose in [(0.0, 0.0, 0.0), (60.0, -100.0, 1.2), (-100.0, 90.0, 2.5)]:
        world.set_pose(*pose)
        folded = world.ir_noise_free()
        world._ir_mean_uniform, kept = None, world._ir_mean_uniform
        per_ray = world.ir_noise_free()
        world._ir_mean_uniform = kept
        assert np.allclose(folded, per_ray, rtol=1e-12, atol=1e-9)
        readings.append(folded)
    assert max(r.max() for r in readings) > 100  # something is seen near
    mixed = World(open_room(), seed=0)  # default reflectivity 1 everywhere: folded too
    assert mixed._ir_mean_uniform is not None
    assert World(load_arena("default"), seed=0)._ir_mean_uniform is None  # it mixes surfaces


def test_readings_round_half_to_even_and_clamp_to_0_1023() -> None:
    world = World(open_room(), seed=0)
    raw = np.array([-3.7, 0.5, 1.5, 2.5, 7.49, 1022.6, 1023.4, 1e6])
    assert world._noisy_reading(raw, 0.0).tolist() == [0, 0, 2, 2, 7, 1023, 1023, 1023]


def test_a_cast_keeps_its_hits_when_the_next_one_reuses_the_scratch_arrays() -> None:
    world = World(load_arena("efsm"), seed=0)
    first_pose, second_pose = _poses(world, 2, 5)
    first = world._fan_cast(*first_pose)
    kept = [np.copy(a) for a in first]
    world._fan_cast(*second_pose)
    world.geometry.cast(*world._all_rays.in_world(*second_pose))
    assert all(np.array_equal(a, b) for a, b in zip(first, kept, strict=True))
