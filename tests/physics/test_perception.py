"""Tile segmentation: rendered egocentric images against the ground-truth tiles."""

import numpy as np
import pytest

from mjnav.physics.backend import MujocoBackend
from mjnav.physics.config import PhysicsConfig
from mjnav.physics.mj import mujoco
from mjnav.physics.perception import label_pixels, segment_tiles
from mjnav.world.config import NavConfig
from mjnav.world.maze import generate_layout
from mjnav.world.tiles import Tile


def place(backend: MujocoBackend, offsets: list[tuple[float, float]], yaws: list[float]) -> None:
    """Shift each robot from its start cell centre by (dx, dy) metres, with a yaw."""
    world = backend.world
    for adr, (dx, dy), yaw in zip([r.qpos_adr for r in world.robots], offsets, yaws, strict=True):
        world.data.qpos[adr : adr + 4] = (dx, dy, 0.0, yaw)
    mujoco.mj_forward(world.model, world.data)


@pytest.mark.parametrize("density", [0.15, 0.25])
def test_segmentation_holds_off_centre_and_under_shading(density):
    """Robots up to 10% of a cell off their centre, any heading: at most 0.1% of tiles wrong."""
    rng = np.random.default_rng(7)
    nav = NavConfig(size=(13, 13), n_agents=3, density=density)
    backend = MujocoBackend(nav, PhysicsConfig())
    wrong = total = 0
    for _ in range(25):
        layout = generate_layout(nav.size, density, nav.n_agents, rng)
        backend.reset(layout)
        for _ in range(4):
            radius = rng.uniform(0.0, 0.05, size=nav.n_agents)  # ≤ 10% of 0.5 m
            angle = rng.uniform(-np.pi, np.pi, size=nav.n_agents)
            offsets = list(zip(radius * np.cos(angle), radius * np.sin(angle), strict=True))
            place(backend, offsets, list(rng.uniform(-np.pi, np.pi, size=nav.n_agents)))
            tiles, _ = backend.observe(list(layout.starts))
            for seen, truth in zip(tiles, backend.true_tiles(list(layout.starts)), strict=True):
                wrong += int((seen != truth).sum())
                total += truth.size
    backend.close()
    assert wrong / total <= 0.001, f"{wrong} of {total} tiles wrong"


def test_segment_tiles_on_a_synthetic_image():
    view, ppt = 5, 8
    image = np.full((view * ppt, view * ppt, 3), 200, np.uint8)  # floor
    image[:ppt, :] = (40, 40, 48)  # a wall row to the north
    image[3 * ppt : 4 * ppt, 0:ppt] = (40, 190, 60)  # the goal, south-west
    image[ppt + 2 : 2 * ppt - 2, 3 * ppt + 2 : 4 * ppt - 2] = (220, 60, 50)  # a robot
    tiles = segment_tiles(image, view)
    assert (tiles[0] == Tile.WALL).all()
    assert tiles[3, 0] == Tile.GOAL
    assert tiles[1, 3] == Tile.AGENT
    assert tiles[2, 2] == Tile.SELF
    assert tiles.dtype == np.int8 and tiles.shape == (view, view)
    # A darker rendering of the same scene (shading) reads the same.
    assert np.array_equal(segment_tiles((image * 0.7).astype(np.uint8), view), tiles)


def test_segment_tiles_rejects_bad_images():
    with pytest.raises(ValueError, match="uint8"):
        segment_tiles(np.zeros((56, 56), np.uint8), 7)


def votes_from_labels(image: np.ndarray, view: int) -> np.ndarray:
    """The vote of ``segment_tiles`` written with numpy over ``label_pixels``'s classes."""
    from mjnav.physics import perception as P

    ppt = image.shape[0] // view
    labels = P.label_pixels(P.white_balance(image)).reshape(view, ppt, view, ppt)
    outer, inner = max(1, ppt // 8), ppt // 4
    ring = labels[:, outer : ppt - outer, :, outer : ppt - outer]
    core = labels[:, inner : ppt - inner, :, inner : ppt - inner]
    n_ring, n_core = (ppt - 2 * outer) ** 2, (ppt - 2 * inner) ** 2
    goal = (ring == Tile.GOAL).sum(axis=(1, 3)) >= P.GOAL_FRACTION * n_ring
    agent = (ring == Tile.AGENT).sum(axis=(1, 3)) >= P.AGENT_FRACTION * n_ring
    wall = (core == Tile.WALL).sum(axis=(1, 3)) >= P.WALL_FRACTION * n_core
    tiles = np.where(wall, np.int8(Tile.WALL), np.int8(Tile.FLOOR))
    tiles[agent] = Tile.AGENT
    tiles[goal] = Tile.GOAL
    tiles[view // 2, view // 2] = Tile.SELF
    return tiles


@pytest.mark.parametrize(("view", "ppt"), [(7, 8), (5, 12), (9, 4)])
def test_compiled_vote_equals_the_vote_over_pixel_labels(view, ppt):
    rng = np.random.default_rng(view * ppt)
    palette = np.array(
        [
            (200, 200, 195),
            (40, 40, 48),
            (40, 190, 60),
            (220, 60, 50),
            (90, 90, 100),
            (120, 230, 120),
            (30, 110, 220),
        ],
        np.uint8,
    )
    for _ in range(40):
        # Blocks of paint of random sizes, then per-pixel noise: many tiles near a threshold.
        blocks = rng.integers(0, len(palette), (view * 4, view * 4))
        image = palette[
            np.kron(blocks, np.ones((ppt // 4 + 1,) * 2, int))[: view * ppt, : view * ppt]
        ]
        noise = rng.integers(-60, 61, image.shape)
        image = np.clip(
            image.astype(int) + noise * (rng.random(image.shape[:2]) < 0.3)[..., None], 0, 255
        ).astype(np.uint8)
        np.testing.assert_array_equal(segment_tiles(image, view), votes_from_labels(image, view))


def test_compiled_labels_equal_opencvs_hsv_on_every_colour():
    from mjnav.physics import perception as P

    rgb = np.arange(2**24, dtype=np.uint32)
    image = np.stack([(rgb >> 16) & 255, (rgb >> 8) & 255, rgb & 255], -1).astype(np.uint8)
    image = image.reshape(4096, 4096, 3)
    np.testing.assert_array_equal(P.label_image(image, P.SDIV, P.HDIV), P.label_pixels(image))


def test_pixel_noise_is_drawn_from_the_env_seed_and_the_segmenter_holds_under_it():
    import mjnav

    def images(seed, **kw):
        env = mjnav.parallel_env("mujoco", size=9, return_image=True, **kw)
        obs, _ = env.reset(seed=seed)
        obs2, *_ = env.step({a: 0 for a in env.agents})
        env.close()
        return [o["image"] for o in (*obs.values(), *obs2.values())]

    clean = images(3)
    noisy, again, other = (
        images(3, pixel_noise=8),
        images(3, pixel_noise=8),
        images(4, pixel_noise=8),
    )
    assert all(np.array_equal(a, b) for a, b in zip(noisy, again, strict=True))  # same seed
    assert not np.array_equal(noisy[0], other[0])  # another seed, another draw
    diff = np.abs(noisy[0].astype(int) - clean[0].astype(int))
    assert 4 < diff.std() < 12 and not np.array_equal(images(3, pixel_noise=0)[0], noisy[0])
    assert all(np.array_equal(a, b) for a, b in zip(images(3, pixel_noise=0), clean, strict=True))


@pytest.mark.slow
def test_tiles_stay_right_under_pixel_noise_on_held_out_layouts():
    from tests.physics.lockstep import run_lockstep

    stats = run_lockstep(10, 0.25, steps=60, size=13, pixel_noise=8)
    assert stats.perception >= 0.999, stats.perception
    assert stats.agreement >= 0.995


def test_pixel_noise_needs_a_generator_and_a_sane_value():
    import mjnav
    from mjnav.world.config import ConfigError

    with pytest.raises(ConfigError, match="pixel_noise=-1"):
        mjnav.parallel_env("mujoco", pixel_noise=-1)
    with pytest.raises(ConfigError, match="light_tint=1.5"):
        mjnav.parallel_env("mujoco", light_tint=1.5)
    backend = MujocoBackend(NavConfig(size=(7, 7)), PhysicsConfig(pixel_noise=4.0))
    layout = generate_layout((7, 7), 0.1, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="pixel_noise need a numpy Generator in reset"):
        backend.reset(layout)
    backend.close()


def test_light_variation_is_drawn_per_episode_from_the_seed_and_the_tiles_hold():
    import mjnav

    kw = {"light_jitter": 0.3, "light_tint": 0.15, "light_tilt": 0.4}

    def lights(seed, **options):
        env = mjnav.parallel_env("mujoco", size=9, **options)
        env.reset(seed=seed)
        m = env.backend.world.model
        out = (m.light_diffuse.copy(), m.light_dir.copy(), np.array(m.vis.headlight.ambient))
        env.close()
        return out

    clean, varied = lights(5), lights(5, **kw)
    assert all(np.array_equal(a, b) for a, b in zip(varied, lights(5, **kw), strict=True))
    assert not np.allclose(varied[0], clean[0]) and not np.allclose(varied[1], clean[1])
    assert not np.allclose(lights(6, **kw)[0], varied[0])  # another seed, another light
    assert np.isclose(np.linalg.norm(varied[1][0]), 1.0)
    assert all(
        np.array_equal(a, b) for a, b in zip(lights(5, light_jitter=0.0), clean, strict=True)
    )


@pytest.mark.slow
def test_tiles_stay_right_under_light_variation_on_held_out_layouts():
    from tests.physics.lockstep import run_lockstep

    stats = run_lockstep(
        8, 0.25, steps=60, size=13, light_jitter=0.3, light_tint=0.15, light_tilt=0.4
    )
    assert stats.perception >= 0.999, stats.perception


def test_a_camera_that_does_not_see_the_goal_renders_no_pad():
    """goal_seen_by hides the pad from the other robots' cameras (its geom group), not
    from the seen robot's or the overview; the images are the same elsewhere."""
    layout = generate_layout((9, 9), 0.1, 2, np.random.default_rng(5))
    view = 17  # every robot of a 9×9 maze sees all of it
    shown = MujocoBackend(NavConfig(size=9, view=view), PhysicsConfig())
    hidden = MujocoBackend(NavConfig(size=9, view=view, goal_seen_by=(1,)), PhysicsConfig())
    starts = list(layout.starts)
    images = []
    for backend in (shown, hidden):
        backend.reset(layout)
        tiles, _ = backend.observe(starts)
        images.append(backend.last_images)
        assert [bool((t == Tile.GOAL).any()) for t in tiles] == [
            backend.nav.sees_goal(i) for i in range(2)
        ]
    goal_pixels = [[int((label_pixels(im) == Tile.GOAL).sum()) for im in ims] for ims in images]
    assert min(goal_pixels[0]) > 0 and goal_pixels[1][1] > 0 and goal_pixels[1][0] == 0
    assert np.array_equal(images[0][1], images[1][1])
    changed = np.any(images[0][0] != images[1][0], axis=-1)
    assert 0 < changed.sum() <= (0.9 * hidden.config.px_per_tile + 1) ** 2  # the pad only
    overview = (label_pixels(hidden.cameras.overview(96)) == Tile.GOAL).sum()
    assert overview > 0
    shown.close()
    hidden.close()
