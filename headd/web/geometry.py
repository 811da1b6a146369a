"""Where a pixel of the right image looks: the direction (azimuth, elevation) of its ray,
with the head model, the calibration and the joints of that image (its metadata's), as
the daemon's explorer reckons directions (so a ``fixate`` of it turns the right camera's
optical axis onto that ray)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from headd.config import Config
from headd.drivers.kinematics import camera_poses, direction_angles
from headd.drivers.model import HeadModel


class PixelError(ValueError):
    """A pixel that has no direction (outside the image, or joints missing)."""


@dataclass(frozen=True)
class ImageGeometry:
    """``model`` as the daemon's explorer aims with it (with a head calibration, in true
    angles: the readings less ``zero_offsets_deg``). The images are the nominal pinhole
    camera's (a calibration remaps them to it)."""

    model: HeadModel
    zero_offsets_deg: Mapping[str, float] = field(default_factory=dict)

    @classmethod
    def of(cls, config: Config) -> ImageGeometry:
        """The config's head model, and its calibration file's head calibration if any."""
        if not config.calibration.file:
            return cls(config.model)
        from headd.calibration.camera import load_calibration
        from headd.calibration.motion import true_angle_model

        camera = config.model.camera
        cal = load_calibration(config.calibration.file, config.head.name, config.model.name,
                               (camera.width, camera.height))
        if cal.kinematics is None:
            return cls(config.model)
        return cls(true_angle_model(config.model, cal.kinematics),
                   dict(cal.kinematics.kinematics.zero_offsets_deg))

    def direction(self, u: float, v: float, readings: Mapping[str, float]
                  ) -> tuple[float, float]:
        """(azimuth, elevation) in degrees of the right image's pixel (u, v) (pixel centres
        at whole numbers) at these encoder ``readings``."""
        cam = self.model.camera
        if not (-0.5 <= u <= cam.width - 0.5 and -0.5 <= v <= cam.height - 0.5):
            raise PixelError(f"pixel ({u:.1f}, {v:.1f}) is outside the "
                             f"{cam.width}x{cam.height} image")
        # Every axis the head has (one it has not is fixed: HeadModel.joints).
        missing = [n for n in self.model.axes if n not in readings]
        if missing:
            raise PixelError(f"the image's joints lack {', '.join(missing)}: no direction "
                             "for its pixels")
        true = {n: float(readings[n]) - self.zero_offsets_deg.get(n, 0.0) for n in readings}
        _, right = camera_poses(self.model, true)
        return direction_angles(right.ray(u, v, cam.focal_px, cam.cx, cam.cy))
