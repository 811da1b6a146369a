"""Phase-based Gabor disparity on a pyramid (Hansen & Sommer §3): plain numpy/OpenCV."""

from headd.vision.disparity import (DEFAULT_PARAMS, LevelMaps, PhaseParams, center_disparity,
                                    check_pair, confidence_energy, confidence_map,
                                    disparity_map, level_maps)
from headd.vision.correlation import correlation_shift, patch_similarity
from headd.vision.gabor import DEFAULT_FILTER, GaborFilter
from headd.vision.pyramid import BINOMIAL7, max_levels, pyramid

__all__ = ["BINOMIAL7", "DEFAULT_FILTER", "DEFAULT_PARAMS", "GaborFilter", "LevelMaps",
           "PhaseParams", "center_disparity", "check_pair", "confidence_energy",
           "confidence_map", "correlation_shift", "disparity_map", "level_maps", "max_levels",
           "patch_similarity", "pyramid"]
