"""Phase-based Gabor disparity on a pyramid (Hansen & Sommer §3): plain numpy/OpenCV.

``gabor`` the filter, ``pyramid`` the binomial pyramid, ``params`` the measurement's
parameters, ``pair`` the input checks, ``confidence`` the confidence rule (§3.1.2),
``phase`` one level's phases and one pass of the measurement, ``level`` what one level
shows (the centre disparity, the confidence energy, figures' maps), ``dense`` the
coarse-to-fine map, ``concurrency`` its helper thread and OpenCV's thread setting,
``correlation`` the coarse search for what phase cannot reach.
"""

from headd.vision.confidence import confidence_map
from headd.vision.correlation import correlation_shift, patch_similarity
from headd.vision.dense import disparity_map
from headd.vision.gabor import DEFAULT_FILTER, GaborFilter
from headd.vision.level import LevelMaps, center_disparity, confidence_energy, level_maps
from headd.vision.pair import check_pair
from headd.vision.params import DEFAULT_PARAMS, PhaseParams
from headd.vision.pyramid import BINOMIAL7, max_levels, pyramid

__all__ = ["BINOMIAL7", "DEFAULT_FILTER", "DEFAULT_PARAMS", "GaborFilter", "LevelMaps",
           "PhaseParams", "center_disparity", "check_pair", "confidence_energy",
           "confidence_map", "correlation_shift", "disparity_map", "level_maps", "max_levels",
           "patch_similarity", "pyramid"]
