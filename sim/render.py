"""Pinhole rendering (fx, fy, cx, cy) of a scene of textured rectangles, with an
inverse-depth z-buffer.

Each tile is drawn by one ``cv2.warpPerspective`` through the homography from its
texture to the image (the plane's), over the tile's projected bounding box only; 1/z
of a plane is affine in pixel coordinates, so the z-buffer test costs two
operations per pixel. The texture's mip level follows the tile's distance, so far
walls do not alias. The polygon is clipped to the near plane first, since a plane
crossing behind the camera has no homography there.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import cv2
import numpy as np

from headd.drivers.kinematics import CameraPose
from headd.drivers.model import CameraSpec
from headd.sim.scene import Scene, Surface

NEAR_MM = 10.0


def _clip_near(points: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman against z >= near, for a polygon in camera coordinates."""
    out = []
    n = len(points)
    for i in range(n):
        a, b = points[i], points[(i + 1) % n]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


class Renderer:
    """Renders grey 8-bit images of one scene for cameras of one kind."""

    def __init__(self, scene: Scene, camera: CameraSpec, *,
                 intrinsics: tuple[float, float, float, float] | None = None,
                 size: tuple[int, int] | None = None) -> None:
        """``intrinsics`` (fx, fy, cx, cy) and ``size`` (width, height) of the image drawn,
        if not ``camera``'s: a unit's camera, or the canvas its lens remaps."""
        self.scene = scene
        self.camera = camera
        f = camera.focal_px
        self.fx, self.fy, self.cx, self.cy = intrinsics or (f, f, camera.cx, camera.cy)
        self.K = np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])
        self.size = size or (camera.width, camera.height)
        tiles = scene.tiles
        # Per tile, once, as arrays: visibility and projection then cost a few array
        # operations per frame instead of a Python loop over every tile.
        self._normals = np.array([t.normal for t in tiles])
        self._origins = np.array([t.origin for t in tiles])
        self._corners = np.array([t.corners for t in tiles])          # (N, 4, 3)
        self._u_scaled = np.array([t.u * t.texel_mm for t in tiles])
        self._v_scaled = np.array([t.v * t.texel_mm for t in tiles])
        self._texel_mm = np.array([t.texel_mm for t in tiles])

    def blank(self, size: tuple[int, int]) -> np.ndarray:
        """An image of ``size`` (width, height) of the scene's background alone."""
        w, h = size
        return np.full((h, w, 3) if self.scene.colour else (h, w), self.scene.background,
                       np.uint8)

    def render(self, pose: CameraPose,
               window: tuple[int, int, int, int] | None = None) -> np.ndarray:
        """A grey image, or a BGR one for a scene with colour textures; with ``window``
        (x0, y0, x1, y1, in the image's pixels), that part of it alone, pixel for pixel
        as the whole image has it there."""
        wx0, wy0, wx1, wy1 = window or (0, 0, *self.size)
        image = self.blank((wx1 - wx0, wy1 - wy0))
        inv_depth = np.zeros(image.shape[:2], np.float32)     # 0: nothing drawn yet
        for i, homography, plane, corners, scale_px, box in self._visible(pose):
            if box[0] < wx1 and box[1] < wy1 and box[2] > wx0 and box[3] > wy0:
                self._draw(self.scene.tiles[i], homography, plane, corners, scale_px,
                           box, (wx0, wy0, wx1, wy1), image, inv_depth)
        return image

    def extent(self, pose: CameraPose) -> tuple[int, int, int, int] | None:
        """The box (x0, y0, x1, y1) that holds every tile drawn from ``pose``: the image
        is the background outside it (None: all of it is)."""
        boxes = np.array([box for *_, box in self._visible(pose)]).reshape(-1, 4)
        if not len(boxes):
            return None
        return (int(boxes[:, 0].min()), int(boxes[:, 1].min()),
                int(boxes[:, 2].max()), int(boxes[:, 3].max()))

    def _visible(self, pose: CameraPose) -> Iterator[tuple[int, np.ndarray, np.ndarray,
                                                           np.ndarray, float,
                                                           tuple[int, int, int, int]]]:
        """Each tile seen from ``pose``: its index, texture-to-image homography (at mip
        level 0), plane (1/z = a u + b v + k in pixel coordinates), corners in the image,
        texels a pixel at its nearest, and its box in the image (x0, y0, x1, y1)."""
        w, h = self.size
        R, c = pose.rotation, pose.centre
        fx, fy, cx, cy = self.fx, self.fy, self.cx, self.cy
        cam = (self._corners - c) @ R.T                                    # (N, 4, 3)
        z = cam[..., 2]
        facing = np.einsum("ij,ij->i", self._normals, c - self._origins) > 0
        in_front = (z >= NEAR_MM).all(axis=1)
        partly = facing & ~in_front & (z >= NEAR_MM).any(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([cx + fx * cam[..., 0] / z, cy + fy * cam[..., 1] / z], axis=-1)
        lo = np.floor(uv.min(axis=1)).astype(np.int64)
        hi = np.ceil(uv.max(axis=1)).astype(np.int64) + 1
        whole = facing & in_front & (hi[:, 0] > 0) & (lo[:, 0] < w) & (hi[:, 1] > 0) \
            & (lo[:, 1] < h)
        # Per tile, as arrays: the texture-to-image homography and the plane.
        ru = self._u_scaled @ R.T
        rv = self._v_scaled @ R.T
        ro = (self._origins - c) @ R.T
        homography = np.einsum("ij,njk->nik", self.K, np.stack([ru, rv, ro], axis=-1))
        n_cam = self._normals @ R.T
        d_plane = np.einsum("ij,ij->i", n_cam, ro)
        with np.errstate(divide="ignore", invalid="ignore"):
            plane = np.stack([n_cam[:, 0] / (fx * d_plane), n_cam[:, 1] / (fy * d_plane),
                              n_cam[:, 2] / d_plane], axis=1)
            texel_px = fx * self._texel_mm / np.maximum(z.min(axis=1), NEAR_MM)
        for i in np.nonzero(whole | partly)[0]:
            if partly[i]:
                poly = _clip_near(cam[i], NEAR_MM)
                if len(poly) < 3:
                    continue
                corners = np.stack([cx + fx * poly[:, 0] / poly[:, 2],
                                    cy + fy * poly[:, 1] / poly[:, 2]], axis=1)
                near = max(float(poly[:, 2].min()), NEAR_MM)
                scale_px = fx * self.scene.tiles[i].texel_mm / near
                box_lo = np.floor(corners.min(axis=0)).astype(np.int64)
                box_hi = np.ceil(corners.max(axis=0)).astype(np.int64) + 1
            else:
                corners, scale_px, box_lo, box_hi = uv[i], texel_px[i], lo[i], hi[i]
            x0, y0 = max(0, int(box_lo[0])), max(0, int(box_lo[1]))
            x1, y1 = min(w, int(box_hi[0])), min(h, int(box_hi[1]))
            if x0 < x1 and y0 < y1:
                yield i, homography[i], plane[i], corners, scale_px, (x0, y0, x1, y1)

    def _draw(self, tile: Surface, homography: np.ndarray, plane: np.ndarray,
              corners: np.ndarray, texel_px: float, box: tuple[int, int, int, int],
              window: tuple[int, int, int, int], image: np.ndarray,
              inv_depth: np.ndarray) -> None:
        """The part in ``window`` of the tile whose ``box`` is given (both in the whole
        image's pixels), drawn into ``image`` and ``inv_depth``, which are the window."""
        ox, oy = window[:2]
        x0, y0 = max(box[0], ox), max(box[1], oy)
        x1, y1 = min(box[2], window[2]), min(box[3], window[3])
        # The mip level: texels per pixel at the tile's nearest visible point.
        level = 0 if texel_px >= 1 else min(len(tile.mips) - 1,
                                             int(math.log2(1.0 / texel_px)))
        tex = tile.mips[level]
        # pyrDown's pixel j is centred on the finer level's 2j: exactly half, whatever
        # the rounding of the levels' sizes.
        mip_scale = 2.0 ** level
        H = homography.copy()
        H[:, :2] *= mip_scale
        H[0] -= x0 * H[2]
        H[1] -= y0 * H[2]
        roi_w, roi_h = x1 - x0, y1 - y0
        warped = cv2.warpPerspective(tex, H, (roi_w, roi_h), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        if warped.ndim < image.ndim:                    # a grey tile in a colour scene
            warped = cv2.cvtColor(warped, cv2.COLOR_GRAY2BGR)
        # Over the whole box: OpenCV rasterises a polygon's edges differently where they
        # leave the image, so a window's mask of its own would differ along them.
        mask = np.zeros((box[3] - box[1], box[2] - box[0]), np.uint8)
        cv2.fillConvexPoly(mask, np.round((corners - box[:2]) * 16).astype(np.int32), 255,
                           lineType=cv2.LINE_8, shift=4)
        mask = mask[y0 - box[1]:y1 - box[1], x0 - box[0]:x1 - box[0]]
        cx, cy = self.cx, self.cy
        a, b, k = (np.float32(x) for x in plane)
        inv_z = ((np.arange(x0, x1, dtype=np.float32) - cx) * a)[None, :] \
            + ((np.arange(y0, y1, dtype=np.float32) - cy) * b + k)[:, None]
        zroi = inv_depth[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        draw = cv2.bitwise_and(cv2.compare(inv_z, zroi, cv2.CMP_GT), mask)
        # In place, through the views.
        cv2.copyTo(warped, draw, image[y0 - oy:y1 - oy, x0 - ox:x1 - ox])
        cv2.copyTo(inv_z, draw, zroi)
