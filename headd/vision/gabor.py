"""The DC-corrected 7x7 complex Gabor filter of Hansen & Sommer §3.1.1 (eq. 2, 6), separable.

Horizontal: a 7-tap complex carrier under a Gaussian, DC-corrected on the
discrete taps (eq. 6: subtract the Gaussian times a constant so the taps sum
to zero). Vertical: a 7-tap Gaussian. The 2-D filter is their outer product, so
it costs two real 7x7 separable passes instead of a complex 7x7 convolution.

``cv2.sepFilter2D`` correlates. The kernel carries exp(-i w u) so that the
response's phase *increases* with x (a sine cos(w x) gives phase w x): then a
right image shifted left by d (x_right = x_left - d) has phase
phi_r(x) = phi_l(x + d) = phi_l(x) + w d, and d = (phi_r - phi_l) / w.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

_IDENTITY = np.ones(1, np.float32)


@dataclass(frozen=True)
class GaborFilter:
    wavelength_px: float = 6.0   # lambda = 2 pi / w
    bandwidth_t: float = 0.33    # t = 1 / (sigma_x w): one octave
    aspect: float = 2.0          # sigma_x / sigma_y
    size: int = 7
    even: np.ndarray = field(init=False, repr=False, compare=False)
    odd: np.ndarray = field(init=False, repr=False, compare=False)
    vertical: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        u = np.arange(self.size, dtype=np.float64) - (self.size - 1) / 2
        gx = np.exp(-u ** 2 / (2 * self.sigma_x ** 2))
        carrier = np.exp(-1j * self.omega * u)
        dc = (gx * carrier).sum() / gx.sum()            # eq. 6 on the discrete taps
        h = gx * (carrier - dc) / gx.sum()
        gy = np.exp(-u ** 2 / (2 * self.sigma_y ** 2))
        object.__setattr__(self, "even", h.real.astype(np.float32))
        object.__setattr__(self, "odd", h.imag.astype(np.float32))
        object.__setattr__(self, "vertical", (gy / gy.sum()).astype(np.float32))

    @property
    def omega(self) -> float:
        return 2 * math.pi / self.wavelength_px

    @property
    def sigma_x(self) -> float:
        return 1.0 / (self.bandwidth_t * self.omega)

    @property
    def sigma_y(self) -> float:
        return self.sigma_x / self.aspect

    @property
    def kernel(self) -> np.ndarray:
        """The full 7x7 complex kernel (for figures and tests; filtering is separable)."""
        return np.outer(self.vertical, self.even + 1j * self.odd)

    def respond(self, image: np.ndarray, row_step: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Real and imaginary parts of the response, float32. With ``row_step`` 2 only
        every second row is returned (rows 0, 2, ...): the vertical Gaussian has already
        band-limited the response (its gain at that sampling's Nyquist frequency is
        exp(-(pi sigma_y / 2)^2 / 2) = 0.075), so the horizontal passes and everything
        after them do half the work for almost no loss."""
        return self.respond_horizontal(self.smooth_vertical(image, row_step))

    def smooth_vertical(self, image: np.ndarray, row_step: int = 1, *,
                        out: np.ndarray | None = None) -> np.ndarray:
        """The vertical (Gaussian) half of the filter, keeping every ``row_step``-th row
        (a strided view: OpenCV takes it as it is, a copy would cost more than it saves).
        ``out``: a float32 array of the image's shape to filter into."""
        if image.dtype == np.uint8:    # filter2D's uint8 path is twice as slow
            smooth = cv2.sepFilter2D(image, cv2.CV_32F, _IDENTITY, self.vertical, dst=out,
                                     borderType=cv2.BORDER_REFLECT_101)
        else:
            smooth = cv2.filter2D(image, cv2.CV_32F, self.vertical[:, None], dst=out,
                                  borderType=cv2.BORDER_REFLECT_101)
        return smooth[::row_step]

    def respond_horizontal(self, smooth: np.ndarray, *,
                           out: tuple[np.ndarray, np.ndarray] | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
        """The horizontal (complex) half of the filter, on an image already smoothed
        vertically. ``out``: float32 arrays of its shape for the real and imaginary parts."""
        re_out, im_out = out if out is not None else (None, None)
        re = cv2.filter2D(smooth, cv2.CV_32F, self.even[None, :], dst=re_out,
                          borderType=cv2.BORDER_REFLECT_101)
        im = cv2.filter2D(smooth, cv2.CV_32F, self.odd[None, :], dst=im_out,
                          borderType=cv2.BORDER_REFLECT_101)
        return re, im


DEFAULT_FILTER = GaborFilter()
