"""Depth: triangulation from the vergence angles, the cyclopean map, error models."""

from headd.depth.cyclopean import DepthMap
from headd.depth.triangulation import (
                                  Fixation,
                                  fixation_direction,
                                  symmetric_angles,
                                  symmetric_depth,
                                  triangulate,
                                  vergence_relative_error,
                                  vergence_sigma_mm,
)

__all__ = ["DepthMap", "Fixation", "fixation_direction", "symmetric_angles", "symmetric_depth",
           "triangulate", "vergence_relative_error", "vergence_sigma_mm"]
