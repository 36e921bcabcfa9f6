"""The Kinect depth camera, rendered with PyBullet's TinyRenderer.

TinyRenderer samples pixel ``(c, j)`` of an image at whole-pixel coordinates and returns the
rows bottom-up flipped, so with a centred projection column ``c`` looks along
``tan = (c - W/2)/fx`` and row ``r`` along ``(r - (H/2 - 1))/fy``. The Kinect model that
depthimage_to_laserscan assumes (and that Gazebo publishes) is ``(u - cx)/fx`` and
``(v - cy)/fy`` with cx = 320.5, cy = 240.5. ``projection_matrix`` bakes the difference into
the off-centre terms of the projection, so the rendered depth is exactly the pinhole model
the scan conversion uses. The same trick renders just a band of rows: a ``W x h`` image
whose projection is the matching sub-window of the full frustum, bit-equal to those rows of
a full render, at a fraction of the cost.
"""

from __future__ import annotations

import math

import numpy as np

from tb_explore.config import CameraConfig, ScanConfig
from tb_explore.core.depth import buffer_to_depth, scan_band
from tb_explore.msgs import CameraInfo, DepthImage, Header
from tb_explore.sim.pybullet_gateway import pybullet

FRAME_ID = "camera_depth_frame"
_GL_AXES = [1, 2, 0]  # camera axes (left, up, forward) -> OpenGL (x, y, -z) ...
_GL_SIGNS = np.array([-1.0, 1.0, -1.0])  # ... with these signs


def camera_info(cfg: CameraConfig) -> CameraInfo:
    """The CameraInfo message of a camera configuration."""
    return CameraInfo(cfg.width, cfg.height, cfg.fx, cfg.fy, cfg.cx, cfg.cy)


def projection_matrix(
    info: CameraInfo, near: float, far: float, row_offset: int = 0, rows: int | None = None
) -> list[float]:
    """OpenGL projection (column-major, 16 floats) of rows ``row_offset ..`` of the image.

    Chosen so that, in TinyRenderer, output column ``u`` looks along ``(u - cx)/fx`` (right
    positive) and full-image row ``v = row_offset + k`` along ``(v - cy)/fy`` (down positive).
    """
    w = info.width
    h = info.height if rows is None else rows
    p = np.zeros((4, 4))
    p[0, 0] = 2.0 * info.fx / w
    p[0, 2] = 1.0 - 2.0 * info.cx / w
    p[1, 1] = 2.0 * info.fy / h
    p[1, 2] = 1.0 - 2.0 * (h - 1 - info.cy + row_offset) / h
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2.0 * far * near / (far - near)
    p[3, 2] = -1.0
    return p.T.ravel().tolist()


def view_matrix(position: np.ndarray, rotation: np.ndarray) -> list[float]:
    """OpenGL view matrix (column-major) of a camera frame (x forward, y left, z up).

    ``rotation`` has the camera frame's axes as columns, in world coordinates.
    """
    # OpenGL camera: x right, y up, looks along -z; columns (-left, up, -forward), C order
    gl = np.empty((3, 3))
    np.multiply(np.asarray(rotation, dtype=float)[:, _GL_AXES], _GL_SIGNS, out=gl)
    t = (-gl.T @ np.asarray(position, dtype=float)).tolist()
    r0, r1, r2 = gl.tolist()  # the rows of gl are the columns of the view's rotation gl.T
    return [*r0, 0.0, *r1, 0.0, *r2, 0.0, *t, 1.0]


def mount_rotation(yaw: float, pitch: float) -> np.ndarray:
    """Rotation of a camera mounted at ``yaw`` (CCW) and ``pitch`` (positive down)."""
    cy_, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    rz = np.array([[cy_, -sy, 0.0], [sy, cy_, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rz @ ry


class DepthCamera:
    """Renders metric z-depth images (NaN outside (min_depth, max_depth)) on one client."""

    def __init__(self, client: int, cam: CameraConfig, scan: ScanConfig) -> None:
        self.client = client
        self.cfg = cam
        self.info = camera_info(cam)
        self.band_offset, self.band_rows = scan_band(self.info, scan)
        near, far = cam.clip_near, cam.clip_far
        self._proj_full = projection_matrix(self.info, near, far)
        self._proj_band = projection_matrix(self.info, near, far, self.band_offset, self.band_rows)
        self._flags = pybullet.ER_NO_SEGMENTATION_MASK

    def render_buffer(
        self, position: np.ndarray, rotation: np.ndarray, full: bool = False
    ) -> np.ndarray:
        """The raw depth buffer (rows x width, 0..1) from a camera pose: the band or all rows."""
        rows = self.info.height if full else self.band_rows
        img = pybullet.getCameraImage(
            self.info.width,
            rows,
            viewMatrix=view_matrix(position, rotation),
            projectionMatrix=self._proj_full if full else self._proj_band,
            shadow=0,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=self._flags,
            physicsClientId=self.client,
        )
        return np.asarray(img[3], dtype=np.float64).reshape(rows, self.info.width)

    def to_depth(self, buf: np.ndarray, stamp: float, full: bool = False) -> DepthImage:
        """The published DepthImage of a raw buffer from ``render_buffer``."""
        depth = buffer_to_depth(
            buf, self.cfg.clip_near, self.cfg.clip_far, self.cfg.min_depth, self.cfg.max_depth
        )
        offset = 0 if full else self.band_offset
        return DepthImage(Header(float(stamp), FRAME_ID), self.info, depth, row_offset=offset)

    def render(
        self, position: np.ndarray, rotation: np.ndarray, stamp: float, full: bool = False
    ) -> DepthImage:
        """Render from a camera pose (world position, rotation columns forward/left/up).

        Returns only the scan band (``row_offset`` set) unless ``full``.
        """
        return self.to_depth(self.render_buffer(position, rotation, full), stamp, full)
