"""Image quality on held-out views: PSNR and SSIM, over the robot's box and the whole frame.

`psnr_box_ex_edge` is the box's PSNR without the pixel on each side of the mask's edge.
The truth there is a binary mask times a frame whose edge pixels blend robot and floor
(lens, video compression), so no render matches it: on an exact-input Husky field (600
steps) that band held 59 % of the box's squared error, and the box PSNR was 28.2 dB with it,
31.6 dB without. Both are reported.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

Image = npt.NDArray[np.float32]
"""(H, W, 3) float in [0, 1]"""

_C1, _C2 = 0.01**2, 0.03**2
EDGE_PX = 1
"""Half-width of the mask-edge band that `psnr_box_ex_edge` leaves out."""


def psnr(pred: Image, truth: Image) -> float:
    """Peak signal-to-noise ratio in dB of images in [0, 1] (capped at 100 for equal ones)."""
    mse = float(np.mean((np.asarray(pred, np.float64) - np.asarray(truth, np.float64)) ** 2))
    return 100.0 if mse <= 1e-10 else float(-10.0 * np.log10(mse))


def ssim(pred: Image, truth: Image) -> float:
    """Structural similarity (Wang et al. 2004: 11x11 Gaussian window, sigma 1.5), channel mean."""
    a: npt.NDArray[np.float64] = np.asarray(pred, np.float64)
    b: npt.NDArray[np.float64] = np.asarray(truth, np.float64)

    def blur(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return np.asarray(cv2.GaussianBlur(x, (11, 11), 1.5), dtype=np.float64)

    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    s = ((2 * mu_a * mu_b + _C1) * (2 * cov + _C2)) / (
        (mu_a**2 + mu_b**2 + _C1) * (var_a + var_b + _C2)
    )
    return float(s.mean())


def mask_box(mask: npt.NDArray[np.bool_], margin: int = 4) -> tuple[int, int, int, int] | None:
    """The bounding box (x0, y0, x1, y1), exclusive end, of a mask plus `margin`; None if empty."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    h, w = mask.shape
    return (
        max(0, int(xs.min()) - margin),
        max(0, int(ys.min()) - margin),
        min(w, int(xs.max()) + 1 + margin),
        min(h, int(ys.max()) + 1 + margin),
    )


def mask_edge(mask: npt.NDArray[np.bool_], px: int = EDGE_PX) -> npt.NDArray[np.bool_]:
    """Pixels within `px` of the mask's boundary, on either side."""
    m = mask.astype(np.uint8)
    kernel = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    edge: npt.NDArray[np.bool_] = cv2.dilate(m, kernel) != cv2.erode(m, kernel)
    return edge


def view_metrics(pred: Image, truth: Image, mask: npt.NDArray[np.bool_]) -> dict[str, float]:
    """PSNR and SSIM of a render against the masked truth, over the mask's box and the frame;
    the box's PSNR also without the mask's edge band (module docstring)."""
    out = {"psnr_frame": psnr(pred, truth), "ssim_frame": ssim(pred, truth)}
    box = mask_box(mask)
    if box is not None:
        x0, y0, x1, y1 = box
        p, t = pred[y0:y1, x0:x1], truth[y0:y1, x0:x1]
        out["psnr_box"] = psnr(p, t)
        out["ssim_box"] = ssim(p, t)
        keep = ~mask_edge(mask)[y0:y1, x0:x1]
        if keep.any():
            out["psnr_box_ex_edge"] = psnr(p[keep], t[keep])
    return out
