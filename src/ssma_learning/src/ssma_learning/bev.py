"""Bird's-eye view of the front camera (the paper's eq. 16, u = P K T x). ROS-free.

A ``BevProjector`` maps a metric grid on the ground in front of the vehicle into the
camera image and samples it (``cv2.remap``). Grid layout, in base_link (REP 103: x
forward, y left): row 0 is the farthest row, column 0 the leftmost, so the image reads
as a top view with the vehicle at the bottom. Cell (r, c) is centred at

    x = x_max - (r + 0.5) * resolution,   y = y_max - (c + 0.5) * resolution.

Cells whose ground point is behind the camera or projects outside the image are
marked invalid in the returned mask (and set to 0 in the BEV image): invalid is not
black. The ground is flat at ``ground_z`` (base_link at axle height: ground_z = -wheel
radius) unless a height source gives z per cell (e.g. the terrain's elevation around
the vehicle, in base_link).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np


@dataclasses.dataclass(frozen=True)
class BevConfig:
    """Extent and resolution of the bird's-eye grid (defaults here; the commands override).

    The default covers 6.4 m x 6.4 m in 128 x 128 cells of 5 cm. The camera (320x240,
    0.95 m above the ground) sees the ground beyond ~9 m at under a pixel per 10 cm, so a
    longer grid adds smeared cells (and sky, on slopes) more than terrain: measured on the
    same runs and training, 10.24 m at 8 cm gave the supervised CNN 63.3 % mean recall
    (full masks), 6.4 m at 5 cm 75.6 %."""

    x_min: float = 2.65  #: m ahead of base_link of the nearest row (bumper 0.65 m + 2 m, as the paper)
    length: float = 6.4  #: m covered forward
    width: float = 6.4  #: m covered across, centred on base_link's x axis
    resolution: float = 0.05  #: m per BEV pixel

    @property
    def rows(self) -> int:
        return int(round(self.length / self.resolution))

    @property
    def cols(self) -> int:
        return int(round(self.width / self.resolution))

    @property
    def x_max(self) -> float:
        return self.x_min + self.rows * self.resolution

    @property
    def y_max(self) -> float:
        return 0.5 * self.cols * self.resolution

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) in base_link of every cell centre, each (rows, cols)."""
        r = np.arange(self.rows)[:, None]
        c = np.arange(self.cols)[None, :]
        x = self.x_max - (r + 0.5) * self.resolution
        y = self.y_max - (c + 0.5) * self.resolution
        return np.broadcast_to(x, (self.rows, self.cols)), np.broadcast_to(y, (self.rows, self.cols))

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) as floats of points (x, y) in base_link (inverse of cell_centres)."""
        return (self.x_max - np.asarray(x)) / self.resolution - 0.5, (
            self.y_max - np.asarray(y)
        ) / self.resolution - 0.5


class BevProjector:
    """Warps front-camera images onto the BEV grid.

    ``K``: 3x3 intrinsics; ``T_base_optical``: 4x4 pose of camera_optical_frame in
    base_link; ``image_size``: (width, height) of the images.
    """

    def __init__(
        self,
        K: np.ndarray,
        T_base_optical: np.ndarray,
        image_size: tuple[int, int],
        config: BevConfig | None = None,
        ground_z: float = 0.0,
    ):
        self.config = config or BevConfig()
        self.K = np.asarray(K, dtype=float).reshape(3, 3)
        T = np.asarray(T_base_optical, dtype=float).reshape(4, 4)
        # camera <- base: the inverse of the camera's pose in base_link
        self._R = T[:3, :3].T
        self._t = -self._R @ T[:3, 3]
        self.width, self.height = int(image_size[0]), int(image_size[1])
        self.ground_z = float(ground_z)
        self.camera_origin = T[:3, 3].copy()  #: the camera's origin in base_link
        self._flat = self._maps(np.full((self.config.rows, self.config.cols), float(ground_z)))

    def _maps(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, y = self.config.cell_centres()
        pts = np.stack([x, y, z], axis=-1) @ self._R.T + self._t  # (rows, cols, 3) in the optical frame
        depth = pts[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.K[0, 0] * pts[..., 0] / depth + self.K[0, 2]
            v = self.K[1, 1] * pts[..., 1] / depth + self.K[1, 2]
        # Pixel centres are at whole (u, v) (OpenCV / ROS); the image spans [-0.5, size - 0.5].
        valid = (depth > 1e-3) & (u >= -0.5) & (u <= self.width - 0.5) & (v >= -0.5) & (v <= self.height - 0.5)
        map_u = np.where(valid, u, -1.0).astype(np.float32)
        map_v = np.where(valid, v, -1.0).astype(np.float32)
        return map_u, map_v, valid

    def pixel_of_cells(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, valid) of every BEV cell on the flat ground, each (rows, cols)."""
        return self._flat

    def project(self, image: np.ndarray, heights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """BEV image (rows, cols, channels) and its valid mask (rows, cols) of one image.

        ``heights``: ground z per cell in base_link (rows, cols), or None for flat ground.
        """
        image = np.asarray(image)
        if image.ndim < 2 or image.shape[0] != self.height or image.shape[1] != self.width:
            raise ValueError(f"image is {image.shape[:2][::-1]}, the projector expects {(self.width, self.height)}")
        map_u, map_v, valid = self._flat if heights is None else self._maps(np.asarray(heights, dtype=float))
        # Replicate the border: a valid cell within half a pixel of the edge samples the edge pixel.
        bev = cv2.remap(image, map_u, map_v, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        bev[~valid] = 0
        return bev, valid
