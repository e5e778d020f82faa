import os

import numpy as np
import pytest

from hand_fit_env import RegionOfInterest
from hand_fit_env.render import DepthRenderer, EGLDepthRenderer, RendererError, make_renderer


def test_protocol_shapes_and_background(renderer, hand):
    assert isinstance(renderer, DepthRenderer)
    poses = np.stack([hand.rest_pose] * 3)
    depth = renderer.render(poses)
    assert depth.shape == (3, 120, 160) and depth.dtype == np.float32
    assert np.all(depth[:, 0, 0] == 0.0)  # corner: no model
    visible = depth[0][depth[0] > 0]
    # the palm box front is 12 mm in front of the palm centre at 600 mm
    assert 580.0 < visible.min() < 600.0 and visible.max() < 615.0
    # the same pose in another tile of the buffer: same silhouette, depth equal up to rasteriser rounding
    np.testing.assert_array_equal(depth[0] > 0, depth[2] > 0)
    np.testing.assert_allclose(depth[0], depth[2], atol=0.01)
    assert renderer.render(np.zeros((0, 26))).shape == (0, 120, 160)


def test_many_tiles_and_readbacks_agree_with_single_renders(hand, small_camera, rng):
    poses = np.clip(hand.rest_pose + rng.normal(0, 8, (7, 26)), hand.lower, hand.upper)
    with EGLDepthRenderer(hand, small_camera, buffer_size=(320, 240)) as r:  # 4 tiles per readback
        assert r.tiles_per_readback() == 4
        batch = r.render(poses)
        single = np.stack([r.render(p)[0] for p in poses])
    np.testing.assert_array_equal(batch[0], single[0])  # same tile, same pixels
    np.testing.assert_array_equal(batch > 0, single > 0)
    np.testing.assert_allclose(batch, single, atol=0.01)


def test_region_pixels_match_full_frame(renderer, hand):
    region = RegionOfInterest(50, 20, 110, 90)
    pose = hand.rest_pose.copy()
    pose[hand.index("index_mcp_flex")] = 40.0
    full = renderer.render(pose)[0]
    part = renderer.render(pose, region)[0]
    np.testing.assert_array_equal(part > 0, full[region.slices] > 0)
    np.testing.assert_allclose(part, full[region.slices], atol=0.01)


def test_finger_flexion_changes_depth(renderer, hand):
    pose = hand.rest_pose.copy()
    flexed = pose.copy()
    flexed[hand.index("middle_mcp_flex")] = 60.0
    a, b = renderer.render(np.stack([pose, flexed]))
    assert (a > 0).sum() > (b > 0).sum()  # a flexed finger towards the camera covers less of the image


def test_close_is_idempotent_and_closed_renderer_raises(hand, small_camera):
    r = EGLDepthRenderer(hand, small_camera)
    r.render(hand.rest_pose)
    r.close()
    r.close()
    assert r.closed
    with pytest.raises(RendererError, match="closed"):
        r.render(hand.rest_pose)


def test_many_renderers_can_be_created_and_closed(hand, small_camera):
    import os

    with make_renderer(hand, small_camera) as r:  # the first context may open driver files for good
        r.render(hand.rest_pose)
    fds = len(os.listdir("/proc/self/fd"))
    for _ in range(10):
        with make_renderer(hand, small_camera) as r:
            depth = r.render(hand.rest_pose)
            assert depth.shape == (1, *small_camera.shape) and (depth > 0).sum() > 100
        assert r.closed
    assert len(os.listdir("/proc/self/fd")) <= fds + 2


def test_unknown_backend(hand):
    with pytest.raises(ValueError, match="unknown renderer backend 'vulkan'"):
        make_renderer(hand, backend="vulkan")


def test_missing_egl_names_mujoco_gl_and_packages(hand, small_camera, monkeypatch):
    monkeypatch.setitem(os.environ, "MUJOCO_GL", "glfw")
    with pytest.raises(RendererError, match="MUJOCO_GL") as info:
        EGLDepthRenderer(hand, small_camera)
    assert "libegl1 libgl1-mesa-dri" in str(info.value)


def test_egl_context_failure_is_explained(hand, small_camera, monkeypatch):
    import mujoco.egl

    class Broken:
        def __init__(self, *args):
            raise RuntimeError("eglInitialize failed")

    monkeypatch.setattr(mujoco.egl, "GLContext", Broken)
    with pytest.raises(RendererError, match="eglInitialize failed.*MUJOCO_GL=egl.*libegl1"):
        EGLDepthRenderer(hand, small_camera)


def test_missing_camera(tmp_path):
    from hand_fit_env import HandModel

    path = tmp_path / "nocam.xml"
    path.write_text(
        "<mujoco><worldbody><body><joint type='slide' range='0 1'/><geom size='.01'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="no camera named 'depth'"):
        EGLDepthRenderer(HandModel(path))


def test_coarser_tessellation_moves_depth_a_little(hand, small_camera):
    pose = hand.rest_pose.copy()
    pose[hand.index("middle_mcp_flex")] = 35.0
    with (
        EGLDepthRenderer(hand, small_camera) as fine,
        EGLDepthRenderer(hand, small_camera, tessellation=(12, 6)) as coarse,
    ):
        assert fine.tessellation == (28, 16) and coarse.tessellation == (12, 6)
        a, b = fine.render(pose)[0], coarse.render(pose)[0]
    both = (a > 0) & (b > 0)
    assert np.abs(a - b).max() > 0  # really coarser
    assert np.percentile(np.abs(a - b)[both], 95) < 1.5
    assert ((a > 0) != (b > 0)).sum() <= 0.02 * (a > 0).sum()
    with pytest.raises(ValueError, match="tessellation"):
        EGLDepthRenderer(hand, small_camera, tessellation=(2, 1))
