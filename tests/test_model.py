import mujoco
import numpy as np
import pytest

from hand_fit_env import Camera, HandModel, bundled_model_path
from hand_fit_env.render import EGLDepthRenderer

FINGER_JOINTS = {
    f"{finger}_{joint}"
    for finger in ("index", "middle", "ring", "little")
    for joint in ("mcp_flex", "mcp_abd", "pip_flex", "dip_flex")
} | {"thumb_tm_flex", "thumb_tm_abd", "thumb_mcp_flex", "thumb_ip_flex"}


def test_bundled_file_loads_in_plain_mujoco():
    model = mujoco.MjModel.from_xml_path(str(bundled_model_path()))
    assert model.nq == 26
    assert model.ncam >= 1 and model.camera("depth").id >= 0


def test_dof_names_bounds_and_finger_indices(hand):
    assert hand.dim == 26
    assert set(hand.dof_names[6:]) == FINGER_JOINTS
    assert hand.dof_names[:6] == ("global_tx", "global_ty", "global_tz", "global_rx", "global_ry", "global_rz")
    assert list(hand.finger_dofs) == list(range(6, 26))
    assert list(hand.global_dofs) == list(range(6))
    assert np.all(hand.lower < hand.upper)
    # pose units: mm for translation (absolute, the palm starts at z = 600 mm), degrees for angles
    assert hand.lower[2] == pytest.approx(250.0) and hand.upper[2] == pytest.approx(1200.0)
    assert hand.rest_pose[2] == pytest.approx(600.0)
    assert hand.upper[hand.index("index_pip_flex")] == pytest.approx(110.0)
    assert np.all((hand.rest_pose >= hand.lower) & (hand.rest_pose <= hand.upper))


def test_geometry_is_primitives_with_adult_proportions(hand):
    m = hand.mj_model
    primitives = {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_SPHERE),
                  int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), int(mujoco.mjtGeom.mjGEOM_BOX)}
    assert {int(t) for t in m.geom_type} <= primitives
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    # measure the open hand's silhouette at 600 mm with the full-resolution camera
    with EGLDepthRenderer(hand, Camera()) as r:
        depth = r.render(hand.rest_pose)[0]
    rows = np.flatnonzero((depth > 0).any(axis=1))
    mm_per_px = 600.0 / r.camera.fy
    hand_length_mm = (rows[-1] - rows[0] + 1) * mm_per_px
    # palm width: the run of hand pixels through the palm centre column, 30 mm above the centre
    row = depth[int(round(r.camera.cy - 30.0 / mm_per_px))] > 0
    centre = int(round(r.camera.cx))
    left = centre - np.argmin(row[centre::-1])
    right = centre + np.argmin(row[centre:])
    palm_width_mm = (right - left) * mm_per_px
    assert 175 <= hand_length_mm <= 200, hand_length_mm
    assert 75 <= palm_width_mm <= 95, palm_width_mm


def test_pose_qpos_round_trip(hand, rng):
    poses = rng.uniform(hand.lower, hand.upper, size=(7, hand.dim))
    qpos = hand.pose_to_qpos(poses)
    np.testing.assert_allclose(hand.qpos_to_pose(qpos), poses, rtol=0, atol=1e-9)
    # translation: mm -> metres relative to the palm body; angles: degrees -> radians
    assert qpos[0, 2] == pytest.approx(poses[0, 2] / 1000 - 0.6)
    assert qpos[0, 10] == pytest.approx(np.radians(poses[0, 10]))


def test_missing_model_file_names_the_path(tmp_path):
    missing = tmp_path / "nope.xml"
    with pytest.raises(FileNotFoundError, match="nope.xml"):
        HandModel(missing)


def test_invalid_mjcf_and_unsupported_joints(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><geom size='1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="could not load"):
        HandModel(bad)
    free = tmp_path / "free.xml"
    free.write_text("<mujoco><worldbody><body><freejoint/><geom size='1'/></body></worldbody></mujoco>")
    with pytest.raises(ValueError, match="not a hinge or slide"):
        HandModel(free)


def test_validate_poses(hand):
    assert hand.validate_poses(hand.rest_pose).shape == (1, 26)
    assert hand.validate_poses(np.zeros((3, 26), dtype=np.int32)).dtype == np.float64
    with pytest.raises(ValueError, match=r"shape \(26,\) or \(N, 26\)"):
        hand.validate_poses(np.zeros(25))
    with pytest.raises(ValueError, match="NaN or infinite"):
        hand.validate_poses(np.full(26, np.nan))
    with pytest.raises(TypeError, match="dtype"):
        hand.validate_poses(np.array(["a"] * 26))
    with pytest.raises(TypeError, match="dtype"):
        hand.validate_poses(np.zeros(26, dtype=complex))


def test_joint_angle_error(hand):
    a = hand.rest_pose.copy()
    b = a.copy()
    b[hand.index("ring_pip_flex")] += 20.0
    b[0] += 100.0  # translation does not count
    assert hand.joint_angle_error_deg(b, a) == pytest.approx(1.0)


def test_joint_limits_are_the_values_the_mjcf_writes_exactly(hand):
    import re

    written = {}
    for name, low, high in re.findall(r'<joint name="(\w+)"[^>]*range="(\S+) (\S+)"', bundled_model_path().read_text()):
        scale = 1000.0 if name.startswith("global_t") else 1.0
        written[name] = (float(low) * scale, float(high) * scale)
    written["global_tz"] = (written["global_tz"][0] + 600.0, written["global_tz"][1] + 600.0)  # the palm's z
    for i, name in enumerate(hand.dof_names):
        assert (hand.lower[i], hand.upper[i]) == written[name], name  # ==: not one rounding step inside


def test_a_float32_copy_of_a_bound_is_accepted_and_set_to_the_bound(hand):
    for bound in (hand.lower, hand.upper):
        as_float32 = bound.astype(np.float32).astype(np.float64)
        np.testing.assert_array_equal(hand.check_pose(as_float32), bound)
    nudged = hand.upper + 1e-3  # beyond float rounding: still refused, with digits enough to see why
    with pytest.raises(ValueError, match=r"global_tx=300\.001 not in \[-300\.0, 300\.0\]"):
        hand.check_pose(nudged)
