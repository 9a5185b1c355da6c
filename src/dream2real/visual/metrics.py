"""Image fidelity metrics in torch: PSNR and SSIM (Wang et al. 2004, 11x11 Gaussian window, sigma 1.5)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def _as_float(img) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(img) if not isinstance(img, torch.Tensor) else img)
    if t.dtype == torch.uint8:
        return t.float() / 255.0
    return t.float()


def psnr(a, b, mask=None) -> float:
    """PSNR in dB of two (H, W, 3) images (uint8 or float in [0, 1]), optionally over a (H, W) mask."""
    a, b = _as_float(a), _as_float(b)
    se = (a - b) ** 2
    if mask is not None:
        m = torch.as_tensor(np.asarray(mask), dtype=torch.bool)
        se = se[m]
    mse = float(se.mean()) if se.numel() else 0.0
    return float(10 * np.log10(1.0 / max(mse, 1e-12)))


def _gauss(size: int = 11, sigma: float = 1.5) -> torch.Tensor:
    x = torch.arange(size, dtype=torch.float32) - (size - 1) / 2
    g = torch.exp(-(x ** 2) / (2 * sigma ** 2))
    g = g / g.sum()
    return g[:, None] * g[None, :]


def ssim(a, b) -> float:
    """Mean SSIM of two (H, W, 3) images over RGB channels (same constants as skimage / the paper)."""
    x = _as_float(a).permute(2, 0, 1)[None]
    y = _as_float(b).permute(2, 0, 1)[None]
    c = x.shape[1]
    w = _gauss().expand(c, 1, 11, 11)

    def f(t: torch.Tensor) -> torch.Tensor:
        return F.conv2d(t, w, groups=c)  # 'valid' windows only, like skimage's cropping

    mx, my = f(x), f(y)
    sxx, syy, sxy = f(x * x) - mx ** 2, f(y * y) - my ** 2, f(x * y) - mx * my
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    s = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx ** 2 + my ** 2 + c1) * (sxx + syy + c2))
    return float(s.mean())
