"""Writing radiance frames: .npy (exact float64), .png (log stretch, 8-bit), .fits (float32).

The PNG stretch is logarithmic between a floor and the frame's peak so that the faint coma
(1e-6 of the nucleus) and the nucleus are both visible; it is for people, never for numbers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["log_stretch", "write_frame"]


def log_stretch(radiance: NDArray[np.float64], decades: float = 6.0) -> NDArray[np.uint8]:
    """Map a radiance image to 0..255 logarithmically over ``decades`` below its peak."""
    img = np.asarray(radiance, dtype=np.float64)
    peak = float(np.max(img)) if img.size else 0.0
    if not np.isfinite(peak) or peak <= 0:
        return np.zeros(img.shape, dtype=np.uint8)
    floor = peak * 10.0**-decades
    scaled = (np.log10(np.clip(img, floor, peak)) - np.log10(floor)) / decades
    return np.round(255.0 * scaled).astype(np.uint8)


def write_frame(
    path: str | Path, radiance: NDArray[np.float64], header: dict[str, object] | None = None
) -> Path:
    """Write ``radiance`` by the file's suffix: .npy, .png or .fits."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        np.save(p, np.asarray(radiance, dtype=np.float64))
    elif suffix == ".png":
        import cv2

        if not cv2.imwrite(str(p), log_stretch(radiance)):
            raise OSError(f"OpenCV could not write {p}")
    elif suffix in (".fits", ".fit"):
        from astropy.io import fits

        hdu = fits.PrimaryHDU(np.asarray(radiance, dtype=np.float32))
        hdu.header["BUNIT"] = "W m-2 sr-1 nm-1"
        for key, value in (header or {}).items():
            hdu.header[key[:8].upper()] = value
        hdu.writeto(p, overwrite=True)
    else:
        raise ValueError(f"unknown frame format {p.suffix!r} for {p}: use .npy, .png or .fits")
    return p
