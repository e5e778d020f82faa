import mujoco
import numpy as np
import pytest

from hand_fit_env import Camera, HandModel, RegionOfInterest
from hand_fit_env.render import EGLDepthRenderer

SPHERE_MJCF = """
<mujoco>
  <statistic extent="1" center="0 0 0.5"/>
  <visual><map znear="0.05" zfar="5"/></visual>
  <worldbody>
    <camera name="depth" pos="0 0 0" xyaxes="1 0 0 0 -1 0"/>
    <body name="ball">
      <joint name="x" type="slide" axis="1 0 0" range="-1 1"/>
      <joint name="y" type="slide" axis="0 1 0" range="-1 1"/>
      <joint name="z" type="slide" axis="0 0 1" range="0 3"/>
      <geom type="sphere" size="0.008" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""

POINTS_MM = np.array([[0.0, 0.0, 500.0], [80.0, -45.0, 520.0], [-120.0, 90.0, 610.0], [150.0, 110.0, 480.0]])
CAMERAS = [Camera(), Camera(fx=560.0, fy=590.0, cx=280.25, cy=260.75), Camera(fx=575.8, fy=575.8, cx=350.0, cy=200.0)]


@pytest.fixture(scope="module")
def ball(tmp_path_factory) -> HandModel:
    path = tmp_path_factory.mktemp("ball") / "ball.xml"
    path.write_text(SPHERE_MJCF)
    return HandModel(path)


def centroid(depth: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(depth > 0)
    return np.array([u.mean(), v.mean()])


@pytest.mark.parametrize("camera", CAMERAS, ids=["kinect", "off-centre", "off-centre-2"])
def test_sphere_centroid_matches_pinhole_projection(ball, camera):
    with EGLDepthRenderer(ball, camera) as r:
        depth = r.render(POINTS_MM)
    for point, image in zip(POINTS_MM, depth, strict=True):
        expected = camera.project(point)
        assert np.linalg.norm(centroid(image) - expected) < 0.5, (point, centroid(image), expected)
        # depth is along the optical axis: the sphere's nearest point is 8 mm in front of its centre
        assert image[image > 0].min() == pytest.approx(point[2] - 8.0, abs=0.5)


@pytest.mark.parametrize("camera", CAMERAS[1:], ids=["off-centre", "off-centre-2"])
def test_intrinsics_written_to_mjcf_camera_drive_mujocos_own_renderer(ball, camera):
    model = ball.mj_model
    camera.apply_to_model(model, 0)
    data = mujoco.MjData(model)
    with mujoco.Renderer(model, height=camera.height, width=camera.width) as r:
        r.enable_depth_rendering()
        for point in POINTS_MM:
            data.qpos[:] = ball.pose_to_qpos(point)
            mujoco.mj_forward(model, data)
            r.update_scene(data, camera="depth")
            depth = r.render()
            depth = np.where(depth < 4.9, depth, 0.0)  # background is at zfar
            assert np.linalg.norm(centroid(depth) - camera.project(point)) < 0.5


def test_region_render_equals_crop_of_full_render(ball):
    camera = CAMERAS[1]
    region = RegionOfInterest(250, 180, 420, 300)
    with EGLDepthRenderer(ball, camera) as r:
        full = r.render(POINTS_MM[1])[0]
        part = r.render(POINTS_MM[1], region)[0]
    assert part.shape == (region.height, region.width)
    np.testing.assert_array_equal(part > 0, full[region.slices] > 0)
    np.testing.assert_allclose(part, full[region.slices], atol=0.01)


def test_projection_helpers():
    cam = Camera(fx=500.0, fy=400.0, cx=100.0, cy=50.0, width=200, height=100)
    p = cam.backproject(np.array([130.0]), np.array([10.0]), np.array([800.0]))
    np.testing.assert_allclose(cam.project(p), [[130.0, 10.0]])
    crop = cam.crop(RegionOfInterest(20, 5, 120, 60))
    assert (crop.cx, crop.cy, crop.width, crop.height) == (80.0, 45.0, 100, 55)
    half = Camera().scaled(0.5)
    assert (half.width, half.height, half.fx, half.cx) == (320, 240, 287.9, 159.5)
    with pytest.raises(ValueError, match="non-integer"):
        Camera().scaled(0.33)
    with pytest.raises(ValueError, match="focal"):
        Camera(fx=0.0)
    with pytest.raises(ValueError, match="outside"):
        cam.crop(RegionOfInterest(150, 0, 250, 10))


@pytest.mark.parametrize("factor", [0, 0.0, -1, float("nan"), float("inf")])
def test_camera_scaled_refuses_factors_that_are_not_positive_and_finite(factor):
    with pytest.raises(ValueError) as exc:
        Camera().scaled(factor)
    assert "must be a finite number > 0" in str(exc.value)


def test_region_around_mask():
    cam = Camera(width=20, height=10, cx=9.5, cy=4.5)
    mask = np.zeros((10, 20), bool)
    assert cam.region_around(mask, 2) is None
    mask[3:5, 6:9] = True
    assert cam.region_around(mask, 2) == RegionOfInterest(4, 1, 11, 7)
    mask[0, 0] = True
    assert cam.region_around(mask, 2) == RegionOfInterest(0, 0, 11, 7)
