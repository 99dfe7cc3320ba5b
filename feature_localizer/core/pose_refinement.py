"""Refinement of the decomposed pose on the known ground plane.

The decomposition estimates the plane as well as the motion (eight degrees of freedom for six
unknowns), so its pose is noisier than it need be. The plane is known from the map camera's
pose: the map keypoints of the inlier matches are points of the ground whose world coordinates
follow exactly, and the frame camera's pose is refined by Levenberg–Marquardt on their
reprojection error in the frame (planar PnP), starting from the decomposition.
"""

from __future__ import annotations

import cv2
import numpy as np

from feature_localizer.core.map_view import MapView
from feature_localizer.core.rigid_transform import FloatArray, RigidTransform


def ground_points(map_view: MapView, map_xy: FloatArray) -> FloatArray:
    """World points (shape (N, 3), z = 0) that the map pixels (shape (N, 2)) see."""
    K = map_view.camera.K
    rays = np.column_stack([map_xy, np.ones(len(map_xy))]) @ np.linalg.inv(K).T
    depth = map_view.plane_distance / (rays @ map_view.normal_in_camera)
    points = map_view.T_world_cam.apply(rays * depth[:, None])
    points[:, 2] = 0.0  # exactly on the plane, not within rounding of it
    return points


def refine_on_plane(T_world_cam: RigidTransform, frame_xy: FloatArray, world_xyz: FloatArray,
                    K_frame: FloatArray) -> RigidTransform:
    """Minimise the reprojection error of ground points in the frame over the camera pose.

    Parameters
    ----------
    T_world_cam : RigidTransform
        Initial pose of the frame camera.
    frame_xy : ndarray, shape (N, 2)
        Undistorted frame pixels of the points.
    world_xyz : ndarray, shape (N, 3)
        The same points in the world frame.
    K_frame : ndarray, shape (3, 3)

    Returns
    -------
    RigidTransform
        The refined ``T_world_cam``.

    """
    T_cam_world = T_world_cam.inverse()
    rvec_init, _ = cv2.Rodrigues(T_cam_world.R)
    tvec_init = T_cam_world.t.reshape(3, 1).copy()
    rvec, tvec = cv2.solvePnPRefineLM(world_xyz.astype(np.float64),
                                      frame_xy.astype(np.float64), K_frame, np.zeros(4),
                                      rvec_init, tvec_init)
    R_cam_world, _ = cv2.Rodrigues(rvec)
    return RigidTransform(np.asarray(R_cam_world, np.float64),
                          np.asarray(tvec, np.float64).reshape(3)).inverse()
