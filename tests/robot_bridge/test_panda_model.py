import numpy as np
import pytest

from robot_bridge.errors import RobotBridgeError
from robot_bridge.panda_model import collision_urdf_path, load_panda, urdf_cylinders


def test_capsules_have_the_full_urdf_length_and_radius():
    # The upstream half-length bug would make every capsule half as long as the URDF cylinder.
    panda = load_panda()
    cyl = urdf_cylinders(collision_urdf_path())
    caps = [g.geometry for g in panda.capsules.geometryObjects]
    assert len(caps) == len(cyl) == 13
    for (link, r, length), cap, cap_link in zip(cyl, caps, panda.capsule_links):
        assert cap_link == link
        assert cap.radius == pytest.approx(r)
        assert 2.0 * cap.halfLength == pytest.approx(length)


def test_ready_pose_end_effector_matches_franka_ready_pose():
    panda = load_panda()
    # Franka "ready" pose: hand TCP about 0.307 m ahead of the base, 0.487 m above it, centred.
    np.testing.assert_allclose(panda.ee_position_m(panda.q_ready), [0.3069, 0.0, 0.4869], atol=1e-3)
    assert panda.within_limits(panda.q_ready)


def test_base_pose_moves_and_rotates_everything():
    panda = load_panda()
    moved = load_panda(base_position_m=(0.0, 0.6, 0.75), base_rpy_deg=(0.0, 0.0, -90.0))
    p0 = panda.ee_position_m(panda.q_ready)
    # yaw -90 deg maps base x to world -y.
    expected = np.array([p0[1], -p0[0], p0[2]]) + [0.0, 0.6, 0.75]
    np.testing.assert_allclose(moved.ee_position_m(moved.q_ready), expected, atol=1e-9)
    np.testing.assert_allclose(moved.frame_position_m(moved.q_ready, "panda_link0"), [0.0, 0.6, 0.75], atol=1e-12)


def test_model_is_cached_and_limits_are_the_libfranka_ones():
    assert load_panda() is load_panda((0, 0, 0), (0, 0, 0))
    panda = load_panda()
    np.testing.assert_allclose(panda.v_max, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.a_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_allclose(panda.j_max, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    assert panda.q_min.shape == panda.q_max.shape == (7,)
    assert np.all(panda.q_min < panda.q_max)


def test_bad_base_pose_is_a_clear_error():
    with pytest.raises(RobotBridgeError, match="base pose"):
        load_panda(base_position_m=(0.0, float("nan"), 0.0))


def test_visual_meshes_load_on_first_use_only():
    panda = load_panda((0.3, -0.2, 0.1), (0.0, 0.0, 30.0))
    assert "meshes" not in panda._lazy  # loading the robot reads no mesh file
    meshes = panda.meshes
    assert meshes.ngeoms == 11 and panda.meshes is meshes
    # the meshes stand on the base pose as the capsules do
    assert np.allclose(meshes.geometryObjects[0].placement.translation, [0.3, -0.2, 0.1])
