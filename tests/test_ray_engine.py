"""The rendered camera's ray engine: Embree's 16-ray packets against embreex's one-ray
calls on the same scene, and the engine choice."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("trimesh")
pytest.importorskip("embreex")

from ipp3d.errors import ConfigError
from ipp3d.sensing.camera import SensorConfig
from ipp3d.sensing.embree import PACKET, RayScene, _embree, _passes_known_answer
from ipp3d.sensing.rendered import NO_RETURN, RenderedCamera
from ipp3d.sensing.rendered_config import RenderedConfig
from ipp3d.world import World, make_scenario
from ipp3d.world.pose import Pose

needs_packets = pytest.mark.skipif(
    _embree() is None, reason="this embreex has no usable Embree 4 library"
)


def _orchard_camera(side: int) -> RenderedCamera:
    world = World(make_scenario("random", 1000))
    sensor = SensorConfig(model="rendered", rendered=RenderedConfig(width=side, height=side))
    return RenderedCamera(sensor, world)


@needs_packets
def test_the_library_passes_its_known_answer_check() -> None:
    embree = _embree()
    assert embree is not None
    assert _passes_known_answer(embree)


@needs_packets
@pytest.mark.parametrize("side", [33, 64])  # 33 x 33 = 1089 rays: a partial last packet
def test_packets_and_embreex_see_the_same_image(side: int) -> None:
    cam = _orchard_camera(side)
    mesh = cam.mesh
    packets = RayScene(mesh.vertices, mesh.faces, mesh.instance, "packets")
    embreex = RayScene(mesh.vertices, mesh.faces, mesh.instance, "embreex")
    assert (packets.engine, embreex.engine) == ("packets", "embreex")
    assert (side * side) % PACKET or side == 64
    rng = np.random.default_rng(3)
    seen_apple = False
    for _ in range(12):
        x, y, z = rng.uniform(0.05, 0.95, size=3)
        pose = Pose(x, y, z, rng.uniform(-np.pi, np.pi))
        dirs = cam.directions(pose.yaw)
        r_p, l_p = packets.cast(pose.position, dirs, cam.config.max_range, NO_RETURN)
        r_e, l_e = embreex.cast(pose.position, dirs, cam.config.max_range, NO_RETURN)
        np.testing.assert_array_equal(l_p, l_e)
        np.testing.assert_array_equal(np.isfinite(r_p), np.isfinite(r_e))
        np.testing.assert_allclose(r_p[np.isfinite(r_p)], r_e[np.isfinite(r_e)], rtol=1e-6)
        assert np.all(r_p[np.isfinite(r_p)] <= cam.config.max_range)
        seen_apple |= bool((l_p >= 0).any())
    assert seen_apple  # the comparison covered apple labels, not only trees


def test_an_empty_scene_returns_nothing() -> None:
    scene = RayScene(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros(0))
    ranges, labels = scene.cast(np.zeros(3), np.array([[1.0, 0.0, 0.0]], np.float32), 1.0, -7)
    assert np.isinf(ranges).all()
    assert (labels == -7).all()


def test_a_triangle_is_hit_at_its_distance_by_either_engine() -> None:
    vertices = np.array([[2.0, -1.0, -1.0], [2.0, 1.0, -1.0], [2.0, 0.0, 1.0]])
    faces = np.array([[0, 1, 2]])
    dirs = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # float64: cast converts
    for engine in ("auto", "embreex"):
        scene = RayScene(vertices, faces, np.array([5]), engine)
        ranges, labels = scene.cast(np.zeros(3), dirs, 3.0, -1)
        assert ranges[0] == pytest.approx(2.0)
        assert labels[0] == 5
        assert np.isinf(ranges[1])
        assert labels[1] == -1
        short, _ = scene.cast(np.zeros(3), dirs, 1.5, -1)  # the range ends the ray
        assert np.isinf(short).all()


def test_an_unknown_engine_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="engine"):
        RenderedConfig(engine="optix")
    with pytest.raises(ConfigError, match="engine"):
        RayScene(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), "optix")


def _cast_in_child(queue) -> None:
    vertices = np.array([[2.0, -1.0, -1.0], [2.0, 1.0, -1.0], [2.0, 0.0, 1.0]])
    scene = RayScene(vertices, np.array([[0, 1, 2]]), np.array([9]))
    ranges, labels = scene.cast(np.zeros(3), np.array([[1.0, 0.0, 0.0]], np.float32), 3.0, -1)
    queue.put((scene.engine, float(ranges[0]), int(labels[0])))


@needs_packets
def test_a_forked_process_builds_scenes_on_its_own_device() -> None:
    import multiprocessing

    _orchard_camera(16)  # the parent holds a device and a scene
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_cast_in_child, args=(queue,))
    child.start()
    child.join(timeout=60)
    if child.is_alive():  # a deadlocked build: fail, and leave no process behind
        child.kill()
    assert child.exitcode == 0
    assert queue.get(timeout=5) == ("packets", pytest.approx(2.0), 9)


def test_a_missing_embreex_is_a_config_error(monkeypatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "embreex" else real(name, *a)
    )
    with pytest.raises(ConfigError, match=r"ipp3d\[render\]"):
        RayScene(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
