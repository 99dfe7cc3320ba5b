"""Ground resolution of a nadir camera: the thesis's formulas 5.1-5.3.

With ``f_c`` the focal length in pixels, ``S`` the sensor size in metres and ``R`` the resolution
in pixels along the same axis:

- (5.1) effective focal length ``f_e = f_c · S / R`` (metres),
- (5.2) angle of view ``α = 2 · atan(S / (2 f_e))``,
- (5.3) metres per pixel at height ``h``: ``MPP = 2 h · tan(α / 2) / R``.

Substituting, ``MPP = h / f_c``: the sensor size cancels. The height at which a camera matches an
orbital image's resolution (HiRISE: 0.3 m/px) follows by solving (5.3) for ``h``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

#: HiRISE's best ground resolution on Mars, metres per pixel.
HIRISE_MPP = 0.3


def effective_focal_length_m(focal_px: float, sensor_size_m: float, resolution_px: int) -> float:
    """Return the metric focal length of a focal length in pixels (5.1)."""
    return focal_px * sensor_size_m / resolution_px


def angle_of_view_rad(sensor_size_m: float, focal_length_m: float) -> float:
    """Return the full angle of view for a sensor size and a metric focal length (5.2)."""
    return 2.0 * math.atan(sensor_size_m / (2.0 * focal_length_m))


@dataclass(frozen=True)
class NadirCamera:
    """A camera looking straight down, along one image axis.

    Attributes
    ----------
    focal_px : float
        Focal length in pixels (from calibration: fx or fy).
    resolution_px : int
        Pixels along that axis.
    sensor_size_m : float
        Sensor size along that axis, metres (only needed for the angle of view).

    """

    focal_px: float
    resolution_px: int
    sensor_size_m: float

    @property
    def angle_of_view_rad(self) -> float:
        """Full angle of view along the axis (5.1, 5.2)."""
        focal_m = effective_focal_length_m(self.focal_px, self.sensor_size_m, self.resolution_px)
        return angle_of_view_rad(self.sensor_size_m, focal_m)

    def meters_per_pixel(self, height_m: float) -> float:
        """Ground size of one pixel at ``height_m`` above the ground (5.3)."""
        return 2.0 * height_m * math.tan(self.angle_of_view_rad / 2.0) / self.resolution_px

    def height_for(self, target_mpp: float) -> float:
        """Height at which one pixel covers ``target_mpp`` metres (5.3 solved for h)."""
        return target_mpp * self.resolution_px / (2.0 * math.tan(self.angle_of_view_rad / 2.0))
