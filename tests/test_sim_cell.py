"""The work cell, its settling, the head RGB-D camera and ``affordgrasp scene``: real physics,
real rendering, real files."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from affordgrasp.cli import main
from affordgrasp.errors import InputError
from affordgrasp.geometry import BoxSpec
from affordgrasp.io import load_scene, read_depth_png, read_ply
from affordgrasp.sim.camera import DepthNoise, RGBDCamera, intrinsics_from_fovy
from affordgrasp.sim.cell import Cell, CellConfig, SettleConfig, build_scene
from affordgrasp.sim.objects import ObjectSpec, Part, body_name, generate_objects

pytestmark = pytest.mark.sim

SEED = 11


@pytest.fixture(scope="module")
def pile() -> Cell:
    """Six generated objects dropped into the source box and settled."""
    rng = np.random.default_rng(SEED)
    cell, records = build_scene(generate_objects(rng, 6), seed=rng)
    assert len(records) == 6
    return cell


@pytest.fixture(scope="module")
def empty_cell() -> Cell:
    return Cell([])


def _cube(half: float = 0.03) -> ObjectSpec:
    return ObjectSpec(
        name="cube",
        kind="test",
        parts=(Part("box", (half, half, half)),),
        mass=0.2,
        friction=0.8,
        color=(0.9, 0.2, 0.2, 1.0),
        source="test",
    )


# --- physics ------------------------------------------------------------------------------------


def test_a_settled_pile_rests_inside_the_source_box(pile: Cell) -> None:
    """Every object ends in the box, within its walls, at rest."""
    box = pile.source_box
    for s in pile.object_states():
        assert s.in_box, s
        assert not s.in_target
        assert s.speed < 0.02
        lo, hi = box.to_box_frame(s.aabb_min[None])[0], box.to_box_frame(s.aabb_max[None])[0]
        half = np.asarray(box.size) / 2
        assert np.all(np.abs(lo[:2]) <= half[:2] + 1e-3) and np.all(
            np.abs(hi[:2]) <= half[:2] + 1e-3
        )
        assert s.aabb_min[2] >= box.floor_z - 1e-3


def test_a_settled_pile_does_not_interpenetrate(pile: Cell) -> None:
    """No contact overlaps by more than MuJoCo's contact margin (0.5 mm per geom)."""
    contacts = pile.object_contacts()
    assert contacts, "a settled pile touches the box floor"
    assert min(c[2] for c in contacts) >= -2 * pile.config.margin


def test_piles_from_many_seeds_rest_in_the_box_without_overlap() -> None:
    """Over eight seeds, thin walls never sink into each other and nothing falls out."""
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        cell, records = build_scene(generate_objects(rng, 6), seed=rng)
        assert all(r.in_box for r in records), (seed, records)
        worst = min(cell.object_contacts(), key=lambda c: c[2])
        assert worst[2] >= -2 * cell.config.margin, (seed, worst)
        assert cell.warnings() == {}


def test_the_pile_steps_a_second_without_warnings_or_nans(pile: Cell) -> None:
    """One more simulated second: no MuJoCo warning, finite state, objects stay put."""
    before = np.array([s.com for s in pile.object_states()])
    pile.step(round(1.0 / pile.config.timestep))
    assert pile.warnings() == {}
    assert np.all(np.isfinite(pile.data.qpos)) and np.all(np.isfinite(pile.data.qvel))
    after = np.array([s.com for s in pile.object_states()])
    assert np.abs(after - before).max() < 5e-3


@pytest.mark.parametrize("sleep", [True, False])
def test_a_resting_stack_sleeps_and_wakes_as_one_island_when_pushed(sleep: bool) -> None:
    """With sleeping on (the default), a stack at rest sleeps; a force on the lower object
    wakes the upper one too, through their contact, and both rise together. With it off,
    nothing ever sleeps."""
    import mujoco

    stack = [_cube(0.05).renamed("a"), _cube(0.03).renamed("b")]
    cell, _ = build_scene(stack, seed=3, config=CellConfig(sleep=sleep))
    m, d = cell.model, cell.data
    a, b = (m.body(body_name(o)).id for o in stack)
    qa, qb = (m.jnt_qposadr[m.body_jntadr[i]] for i in (a, b))
    d.qpos[qb : qb + 3] = d.qpos[qa : qa + 3] + np.array(
        [0.0, 0.0, 0.0801]
    )  # the test stacks b on a
    d.qpos[qb + 3 : qb + 7] = d.qpos[qa + 3 : qa + 7]
    mujoco.mj_forward(m, d)
    cell.step(1000)
    assert list(d.body_awake[[a, b]]) == ([0, 0] if sleep else [1, 1])
    z0 = d.xpos[[a, b], 2].copy()
    d.xfrc_applied[a, 2] = 10.0  # more than both weights
    cell.step(100)
    assert list(d.body_awake[[a, b]]) == [1, 1]
    rise = d.xpos[[a, b], 2] - z0
    assert rise[0] > 0.1 and abs(rise[1] - rise[0]) < 0.005, rise


def test_the_same_seed_gives_the_same_scene_and_another_seed_another() -> None:
    """Building twice from one seed gives bit-identical object poses."""

    def scene(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        cell, _ = build_scene(generate_objects(rng, 4), seed=rng)
        return np.array(cell.data.qpos)

    a, b, c = scene(3), scene(3), scene(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_an_object_outside_the_box_is_reported(empty_cell: Cell) -> None:
    """in_box is false for an object lying on the table beside the box."""
    cell = Cell([_cube()])
    cell.drop_objects(np.random.default_rng(0))
    assert cell.object_states()[0].in_box
    # Test set-up only: put the cube down on the table in front of the box.
    adr = cell.model.jnt_qposadr[cell.model.body(body_name(cell.objects[0])).jntadr[0]]
    box = cell.source_box
    cell.data.qpos[adr : adr + 3] = [box.center[0] - box.size[0] / 2 - 0.04, 0.0, 0.8]
    cell.step(1)
    assert not cell.object_states()[0].in_box


def test_cell_and_camera_describe_themselves(empty_cell: Cell) -> None:
    """repr names the objects, the robot switch and the camera model."""
    assert repr(Cell([_cube()])).startswith("Cell(objects=['cube'], robot=False")
    assert "robot=False" in repr(CellConfig()) and "max_redrops=2" in repr(CellConfig())
    with RGBDCamera(empty_cell.model, empty_cell.camera) as cam:
        assert "head_camera', 640x480, fx=433.0" in repr(cam)


def test_cell_config_rejects_bad_values() -> None:
    """Invalid layout and physics values raise InputError at construction."""
    with pytest.raises(InputError, match="wall"):
        CellConfig(wall=0.5)
    with pytest.raises(InputError, match="timestep"):
        CellConfig(timestep=0.1)
    with pytest.raises(InputError, match="table"):
        CellConfig(source_box=BoxSpec((0.6, 0, 0.05), (0.4, 0.5, 0.05)))
    with pytest.raises(InputError, match="positive"):
        SettleConfig(lin_tol=0.0)
    with pytest.raises(InputError, match="unique"):
        Cell([_cube(), _cube()])
    with pytest.raises(InputError, match="obstacles"):
        CellConfig(obstacles=((0.5, -0.45, 1.0),))  # type: ignore[arg-type]


def test_an_obstacle_in_the_config_is_a_solid_box_in_the_cell() -> None:
    """``CellConfig.obstacles``: a static box of the given whole size, where the config puts
    it, that stops what falls on it."""
    bar = BoxSpec(center=(0.1, -1.2, 0.3), size=(0.2, 0.1, 0.04), yaw=0.5)
    cell = Cell([_cube()], config=CellConfig(obstacles=(bar,)))
    g = cell.model.geom("cell/obstacle0")
    np.testing.assert_allclose(g.size, [0.1, 0.05, 0.02])
    np.testing.assert_allclose(cell.data.geom_xpos[g.id], bar.center)
    cell.drop_objects(np.random.default_rng(0))  # into the source box, then lifted onto the bar
    m, d = cell.model, cell.data
    body = m.body(body_name(cell.objects[0])).id
    qadr = m.jnt_qposadr[m.body_jntadr[body]]
    d.qvel[m.jnt_dofadr[m.body_jntadr[body]] : m.jnt_dofadr[m.body_jntadr[body]] + 6] = 0.0
    d.qpos[qadr : qadr + 3] = [0.1, -1.2, 0.45]
    d.qpos[qadr + 3 : qadr + 7] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(m, d)
    cell.step(600)
    assert 0.32 < cell.data.xipos[body][2] < 0.40  # resting on the bar, 32 cm up


# --- camera -------------------------------------------------------------------------------------


def test_the_stand_in_camera_sits_where_the_config_says(empty_cell: Cell) -> None:
    """T_robot_camera: origin at head_camera_pos, optical axis pitched 60° down, x to the right."""
    T = empty_cell.T_robot_camera()
    cfg = empty_cell.config
    np.testing.assert_allclose(T.translation, cfg.head_camera_pos, atol=1e-9)
    R = T.rotation()
    pitch = np.deg2rad(cfg.head_camera_pitch_deg)
    np.testing.assert_allclose(R[:, 2], [np.cos(pitch), 0, -np.sin(pitch)], atol=1e-9)
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-9)


def test_intrinsics_from_the_fov_are_the_teams() -> None:
    """58° vertical at 640 x 480 gives fx = fy = 432.97 px, principal point at the centre."""
    it = intrinsics_from_fovy(58.0, 640, 480)
    assert it.fx == pytest.approx(432.97146, abs=1e-3) and it.fy == it.fx
    assert (it.cx, it.cy) == (319.5, 239.5)


def test_depth_of_the_box_floor_matches_its_geometry(empty_cell: Cell) -> None:
    """Every pixel whose ray meets the visible box floor has that ray's depth within 0.5 mm, and
    the noisy frames scatter around it with the noise model's sigma and ~1 % dropout."""
    box = empty_cell.source_box
    with RGBDCamera(empty_cell.model, empty_cell.camera) as cam:
        frame = cam.capture(empty_cell.data)
        noisy = cam.capture_many(empty_cell.data, 2, np.random.default_rng(1))
    it, T = frame.intrinsics, frame.T_robot_camera
    v, u = np.mgrid[0 : it.height, 0 : it.width]
    rays_camera = np.stack([(u - it.cx) / it.fx, (v - it.cy) / it.fy, np.ones(u.shape)], axis=-1)
    rays_robot = rays_camera @ T.rotation().T
    depth_expected = (box.floor_z - T.translation[2]) / rays_robot[..., 2]  # z_camera of the hit
    hit = T.translation + depth_expected[..., None] * rays_robot
    # The part of the floor the near wall does not hide from the head camera.
    visible = (hit[..., 0] > 0.52) & (hit[..., 0] < 0.80) & (np.abs(hit[..., 1]) < 0.25)
    assert visible.sum() > 20_000
    z = frame.depth[visible].astype(np.float64)
    assert np.abs(z - depth_expected[visible]).max() < 5e-4

    dz = noisy[0].depth[visible] - z
    returned = noisy[0].depth[visible] > 0
    expected_sigma = DepthNoise().sigma(z[returned]).mean()
    assert np.std(dz[returned]) == pytest.approx(expected_sigma, rel=0.1)
    assert 0.007 < 1 - returned.mean() < 0.013  # ~1 % dropout
    assert not np.array_equal(noisy[0].depth, noisy[1].depth)


def test_depth_of_a_cube_of_known_size_matches_its_pose() -> None:
    """Pixels the segmentation labels as a 6 cm cube back-project onto that cube's surface."""
    cube = _cube(0.03)
    cell = Cell([cube])
    cell.drop_objects(np.random.default_rng(2))
    state = cell.object_states()[0]
    with RGBDCamera(cell.model, cell.camera) as cam:
        frame = cam.capture(cell.data)
        seg = cam.render_segmentation(cell.data)
    cube_geoms = np.flatnonzero(cell.model.geom_bodyid == cell.model.body(body_name(cube)).id)
    mask = np.isin(seg, cube_geoms) & (frame.depth > 0)
    assert mask.sum() > 300
    v, u = np.nonzero(mask)
    it = frame.intrinsics
    z = frame.depth[v, u].astype(np.float64)
    p_camera = np.stack([(u - it.cx) * z / it.fx, (v - it.cy) * z / it.fy, z], axis=1)
    p_robot = frame.T_robot_camera.apply(p_camera)
    R = np.array(cell.data.xmat[cell.model.body(body_name(cube)).id]).reshape(3, 3)
    p_cube = (p_robot - state.position) @ R
    # Every point on the surface: inside the cube, and on one of its faces.
    assert np.abs(p_cube).max() < 0.03 + 1e-3
    assert np.abs(np.abs(p_cube).max(axis=1) - 0.03).max() < 1e-3
    # It rests flat on the floor: the top 6 cm (+ contact gap) above it.
    assert state.aabb_max[2] - cell.source_box.floor_z == pytest.approx(0.06, abs=2e-3)


def test_a_robot_cell_with_other_physics_options_compiles_without_warnings() -> None:
    """The cell's timestep and cone are the robot's too: attaching it raises no MuJoCo
    option conflict, and the compiled model has the cell's values."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cell = Cell([], config=CellConfig(robot=True, timestep=0.002, cone="pyramidal"))
    assert cell.model.opt.timestep == pytest.approx(0.002)
    assert cell.model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL


def test_shadows_change_only_the_colour_image() -> None:
    """With the light's shadows the cube darkens the floor beside it; depth is identical."""
    cell = Cell([_cube(0.03)])
    cell.drop_objects(np.random.default_rng(2))
    with (
        RGBDCamera(cell.model, cell.camera) as plain,
        RGBDCamera(cell.model, cell.camera, shadows=True) as shaded,
    ):
        rgb0, depth0 = plain.render(cell.data)
        rgb1, depth1 = shaded.render(cell.data)
    assert np.array_equal(depth0, depth1)
    darker = rgb1.astype(int).sum(axis=2) < rgb0.astype(int).sum(axis=2) - 30
    assert darker.sum() > 200, "no shadow drawn"
    assert not (rgb1.astype(int).sum(axis=2) > rgb0.astype(int).sum(axis=2) + 30).any()


def test_noise_model_keeps_holes_and_is_seeded() -> None:
    """Zero depth stays zero, the same seed gives the same noise, edge dropout hits edges."""
    depth = np.full((100, 100), 1.0, np.float32)
    depth[:, 50:] = 1.5
    depth[:5] = 0.0
    noise = DepthNoise(dropout=0.0, edge_dropout=1.0)
    a = noise.apply(depth, np.random.default_rng(3))
    b = noise.apply(depth, np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert np.all(a[:5] == 0)
    assert np.all(a[10:, 49:51] == 0)  # both sides of the 0.5 m step
    assert np.all(a[10:, 10:40] > 0)
    with pytest.raises(InputError):
        DepthNoise(dropout=1.5)


def test_point_clouds_carry_pixels_colours_and_both_frames(empty_cell: Cell) -> None:
    """The robot-frame cloud is the camera-frame cloud moved by T_robot_camera."""
    with RGBDCamera(empty_cell.model, empty_cell.camera) as cam:
        frame = cam.capture(empty_cell.data, np.random.default_rng(0))
    cam_cloud = frame.to_point_cloud()
    rob_cloud = frame.to_point_cloud(frame="robot")
    assert cam_cloud.frame == "camera" and rob_cloud.frame == "robot"
    assert len(cam_cloud) == int((frame.depth > 0).sum())
    np.testing.assert_allclose(
        rob_cloud.points, frame.T_robot_camera.apply(cam_cloud.points), atol=1e-5
    )
    assert cam_cloud.pixels is not None and cam_cloud.colors is not None
    u, v = cam_cloud.pixels[:5].T
    np.testing.assert_allclose(cam_cloud.points[:5, 2], frame.depth[v, u])
    assert np.array_equal(cam_cloud.colors[:5], frame.rgb[v, u])


def test_the_robot_cell_uses_the_robots_head_camera() -> None:
    """With ARMAR-6 attached the head camera is the robot's, where the stand-in would be."""
    cell = Cell([], config=CellConfig(robot=True))
    assert cell.camera == "armar6/head_camera"
    standin = Cell([]).T_robot_camera()
    T = cell.T_robot_camera()
    np.testing.assert_allclose(T.translation, standin.translation, atol=0.01)
    np.testing.assert_allclose(T.rotation(), standin.rotation(), atol=0.01)
    fovy = cell.model.cam_fovy[cell.model.camera(cell.camera).id]
    assert fovy == pytest.approx(cell.config.head_camera_fovy_deg, abs=0.01)
    cell.step(250)
    assert np.all(np.isfinite(cell.data.qpos))


# --- the CLI ------------------------------------------------------------------------------------


def _run_scene(out: Path, *extra: str) -> int:
    return main(
        ["scene", "--seed", "5", "--n-objects", "3", "--frames", "2", "--out", str(out), *extra]
    )


def test_scene_command_writes_a_complete_scene(tmp_path: Path) -> None:
    """Frames, images, labels and a scene.json that load_scene reads; same seed, same scene."""
    out = tmp_path / "scene"
    picture = tmp_path / "overview.png"
    assert _run_scene(out, "--picture", str(picture)) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {
        "frame_0.ply",
        "frame_1.ply",
        "rgb.png",
        "depth.png",
        "labels.npy",
        "scene.json",
    }
    assert picture.stat().st_size > 10_000

    scene = load_scene(out / "scene.json")
    assert scene.depth_scale == 0.0001 and scene.intrinsics is not None
    objects = scene.extra["objects"]
    assert len(objects) == 3 and all(o["in_box"] for o in objects)
    for o in objects:
        assert np.all(np.asarray(o["aabb_min"]) <= o["position"])
        assert np.all(np.asarray(o["position"]) <= o["aabb_max"])
    assert BoxSpec.from_dict(scene.extra["target_box"]) == CellConfig().target_box

    cloud = read_ply(out / "frame_0.ply")
    assert len(cloud) > 100_000 and cloud.colors is not None
    in_box = scene.box.contains(scene.T_robot_camera.apply(cloud.points))
    assert in_box.sum() > 10_000
    depth = read_depth_png(out / "depth.png", intrinsics=scene.intrinsics, depth_scale=0.0001)
    assert len(depth) > len(cloud)  # clean depth has no dropout
    labels = np.load(out / "labels.npy")
    assert labels.shape == (480, 640) and set(np.unique(labels)) <= {-1, 0, 1, 2}
    assert [o["visible_pixels"] for o in objects] == [int((labels == i).sum()) for i in range(3)]

    again = tmp_path / "again"
    assert _run_scene(again) == 0
    assert json.loads((again / "scene.json").read_text()) == json.loads(
        (out / "scene.json").read_text()
    )
    assert (again / "frame_1.ply").read_bytes() == (out / "frame_1.ply").read_bytes()


def test_scene_command_failures_leave_no_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad object file fails with a message and leaves neither DIR nor a temporary folder; a
    DIR with files in it is refused without --overwrite and left as it was."""
    out = tmp_path / "scene"
    bad = tmp_path / "bad.stl"
    bad.write_text("not a mesh")
    assert _run_scene(out, "--objects", str(bad)) == 2
    assert "bad.stl" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [bad]

    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert _run_scene(out) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_a_still_scene_is_not_rendered_twice_but_a_moved_one_is(empty_cell: Cell) -> None:
    """Two captures of an unchanged cell share one clean render (the noise differs); once an
    object has moved, the next capture shows it where it is now."""
    cell = Cell([_cube()])
    cell.drop_objects(np.random.default_rng(0))
    cam = RGBDCamera(cell.model, cell.camera, noise=DepthNoise())
    renders = []
    real_render = cam._render  # count the real renders behind the cache

    def counting(data: object) -> tuple[np.ndarray, np.ndarray]:
        renders.append(1)
        return real_render(data)  # type: ignore[arg-type]

    cam._render = counting  # type: ignore[method-assign]
    rng = np.random.default_rng(1)
    a, b = cam.capture(cell.data, rng), cam.capture(cell.data, rng)
    assert len(renders) == 1
    assert np.array_equal(a.rgb, b.rgb) and not np.array_equal(a.depth, b.depth)
    clean = cam.render(cell.data)[1]
    adr = cell.model.jnt_qposadr[cell.model.body(body_name(cell.objects[0])).jntadr[0]]
    cell.data.qpos[adr : adr + 2] += 0.1  # test set-up: move the cube 14 cm
    cell.step(1)
    moved = cam.render(cell.data)[1]
    assert len(renders) == 2
    assert np.count_nonzero(np.abs(moved - clean) > 0.01) > 500
