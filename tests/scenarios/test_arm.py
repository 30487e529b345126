import numpy as np
import pytest

from scenarios.arm import ArmKinematics
from hrc_localizer.scenario_bridge import paper_cell_spec


@pytest.mark.parametrize("name", ["arm1", "arm2", "arm3"])
def test_arm_trajectories_respect_the_panda_limits(run, name):
    from robot_bridge.panda_model import load_panda

    r = run(name, 1)
    panda = load_panda(r.cell.robot_base_position_m, r.cell.robot_base_rpy_deg)
    t, q = r.joints
    assert np.all(q >= panda.q_min - 1e-9) and np.all(q <= panda.q_max + 1e-9)
    dt = np.diff(t)[0]
    dq = np.diff(q, axis=0) / dt
    ddq = np.diff(dq, axis=0) / dt
    assert np.all(np.abs(dq) <= panda.v_max * 1.001)
    assert np.all(np.abs(ddq) <= panda.a_max * 1.01)
    assert np.ptp(q, axis=0).max() > 0.5   # it does move


def test_arm_tag_is_the_forward_kinematics_of_the_joints(run):
    from robot_bridge.panda_model import load_panda

    r = run("arm2", 1)
    panda = load_panda(r.cell.robot_base_position_m, r.cell.robot_base_rpy_deg)
    t_j, q = r.joints
    t_truth = r.truth[0] / 1e9
    # truth is at 20 Hz, joints at 100 Hz on the same grid: compare every fifth joint sample
    idx = np.searchsorted(t_j, t_truth[::50])
    for i, k in zip(range(0, len(t_truth), 50), idx):
        assert np.allclose(panda.ee_position_m(q[k]), r.truth[1][i], atol=1e-9)


def test_robot_base_pose_comes_from_the_cell():
    import scenarios
    paper = paper_cell_spec()
    moved = scenarios.CellSpec(anchors=paper.anchors, robot_base_position_m=(1.0, 0.0, 0.75),
                               robot_base_rpy_deg=(0.0, 0.0, 0.0))
    a = scenarios.simulate("arm1", 1, paper_cell_spec(), duration_s=5.0).truth[1]
    b = scenarios.simulate("arm1", 1, moved, duration_s=5.0).truth[1]
    assert np.linalg.norm(a.mean(0) - b.mean(0)) > 0.5


def test_tag_mount_links_do_not_occlude():
    from robot_bridge.panda_model import load_panda
    k = ArmKinematics(load_panda((0.0, 0.6, 0.75), (0.0, 0.0, -90.0)))
    assert len(k.occluders) == 13 - 5  # link7 (two capsules), hand and fingers carry the tag
