"""The distorted flight renderer, checked against geometry: markers, homographies, aliasing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from feature_localizer.core.calibration_files import load_camchain
from feature_localizer.core.features import create_feature_algorithm
from feature_localizer.core.footprint import apply_homography, frame_corners, plane_to_image
from feature_localizer.core.homography import estimate_homography
from feature_localizer.core.matching import DescriptorMatcher
from feature_localizer.core.rigid_transform import RigidTransform
from feature_localizer.core.undistortion import Undistorter
from feature_localizer.package_files import package_file
from feature_localizer.sim.camera_renderer import CameraRenderer
from feature_localizer.sim.plane_view import GroundTexture
from feature_localizer.sim.trajectories import attitude

CAMERAS = load_camchain(package_file('config/camchain.yaml'))
CAM0 = CAMERAS['cam0'].model          # 752×480, radtan k1 = -0.283
NADIR = np.diag([1.0, -1.0, -1.0])


def camera_pose(x, y, z, roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0) -> RigidTransform:
    R = attitude(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    return RigidTransform.from_rotation_translation(R @ NADIR, [x, y, z])


def marker_texture(points_xy, gsd, size=3000, sigma_texels=3.0) -> GroundTexture:
    """Black ground with a Gaussian spot at each world point."""
    texture = GroundTexture(np.zeros((size, size), np.uint8), gsd)
    texels = apply_homography(texture.plane_to_texture(), points_xy)
    ys, xs = np.mgrid[0:size, 0:size]
    image = np.zeros((size, size), np.float64)
    for u, v in texels:
        window = (slice(int(v) - 15, int(v) + 16), slice(int(u) - 15, int(u) + 16))
        image[window] += np.exp(-((xs[window] - u) ** 2 + (ys[window] - v) ** 2)
                                / (2 * sigma_texels ** 2))
    return GroundTexture(np.clip(image * 250, 0, 255).astype(np.uint8), gsd)


@pytest.mark.slow
@pytest.mark.parametrize('pose', [camera_pose(0.05, -0.03, 1.2, 8, -5, 30),
                                  camera_pose(-0.1, 0.1, 0.9, -3, 9, 200)])
def test_ground_points_appear_at_the_distorted_pixel_the_camera_model_predicts(pose):
    """Rendered spots' centroids lie within 0.3 px of ``CameraModel.project`` of their centres.

    The markers cover the whole frame, corners included, where radtan distortion moves
    points by tens of pixels: the renderer's distortion is the model's, not an approximation.
    """
    xs, ys = np.meshgrid(np.linspace(-1.2, 1.2, 25), np.linspace(-1.2, 1.2, 25))
    points = np.column_stack([xs.ravel(), ys.ravel()])
    image = CameraRenderer(marker_texture(points, 0.002), CAM0).render(pose).astype(np.float64)
    in_camera = pose.inverse().apply(np.column_stack([points, np.zeros(len(points))]))
    predicted = CAM0.project(in_camera)
    undistorted = apply_homography(CAM0.K, in_camera[:, :2] / in_camera[:, 2:3])
    errors, largest_shift = [], 0.0
    for (u, v), (u0, v0) in zip(predicted, undistorted, strict=True):
        if not (12 <= u <= CAM0.width - 13 and 12 <= v <= CAM0.height - 13):
            continue
        rows, cols = slice(round(v) - 9, round(v) + 10), slice(round(u) - 9, round(u) + 10)
        patch = image[rows, cols]
        ys_, xs_ = np.mgrid[rows, cols]
        centroid = np.array([(patch * xs_).sum(), (patch * ys_).sum()]) / patch.sum()
        errors.append(np.linalg.norm(centroid - [u, v]))
        largest_shift = max(largest_shift, math.hypot(u - u0, v - v0))
    assert len(errors) >= 100
    assert largest_shift > 20.0  # the test reaches where distortion matters
    assert max(errors) <= 0.3, max(errors)


def test_map_to_frame_homography_from_the_poses_matches_the_one_estimated_from_images(
        forest_texture):
    """Undistort a rendered frame, estimate frame → map with SIFT; compare with the poses'."""
    texture = GroundTexture(forest_texture.image, 0.00175)
    map_camera = CAMERAS['cam1'].model
    T_map = camera_pose(0.0, 0.0, 1.0)
    T_frame = camera_pose(0.08, -0.05, 1.1, 6, -4, 35)
    map_image = CameraRenderer(texture, map_camera).render(T_map)
    undistorter = Undistorter(CAM0)
    frame = undistorter.undistort_image(CameraRenderer(texture, CAM0).render(T_frame))
    K_rect = undistorter.output.K
    H_true = plane_to_image(map_camera.K, T_map) @ np.linalg.inv(plane_to_image(K_rect, T_frame))

    sift = create_feature_algorithm('SIFT')
    f_frame, f_map = sift.detect_and_compute(frame), sift.detect_and_compute(map_image)
    matcher = DescriptorMatcher(sift.norm)
    matcher.set_map(f_map.descriptors)
    matches = matcher.match(f_frame.descriptors)
    estimate = estimate_homography(f_frame.points_xy[matches.frame_idx],
                                   f_map.points_xy[matches.map_idx], CAM0.size, map_camera.size)
    assert estimate.failure is None and estimate.inliers >= 100
    corners = frame_corners(*CAM0.size)
    error = np.linalg.norm(apply_homography(estimate.H, corners)
                           - apply_homography(H_true, corners), axis=1)
    assert error.mean() <= 1.0, error


def test_texture_finer_than_the_pixels_is_averaged_not_aliased():
    """A one-texel checkerboard seen at ~6 texels per pixel renders as flat mid-grey.

    Single-sample lookups would return black or white at random (a standard deviation near
    127 that shimmers from frame to frame); area sampling gives the mean, 127.5.
    """
    size = 4000
    checker = ((np.add.outer(np.arange(size), np.arange(size)) % 2) * 255).astype(np.uint8)
    texture = GroundTexture(checker, 0.001)
    renderer = CameraRenderer(texture, CAM0)
    views = [renderer.render(camera_pose(dx, 0.0, 2.6, 0, 0, 10)).astype(np.float64)
             for dx in (0.0, 0.0004)]        # moved by less than a texel
    for view in views:
        interior = view[60:-60, 100:-100]
        assert abs(interior.mean() - 127.5) < 3.0
        assert interior.std() < 12.0
    assert np.abs(views[0] - views[1])[60:-60, 100:-100].mean() < 6.0


def test_a_view_above_the_horizon_is_refused():
    texture = GroundTexture(np.zeros((100, 100), np.uint8), 0.01)
    renderer = CameraRenderer(texture, CAM0)
    with pytest.raises(ValueError, match='above the horizon'):
        renderer.render(camera_pose(0, 0, 1.0, 0, 70, 0))
    with pytest.raises(ValueError, match='not above the ground'):
        renderer.render(camera_pose(0, 0, -1.0))
