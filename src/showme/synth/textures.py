"""Object textures, skin tones, sleeve colours and backgrounds (all from this repository or scikit-image).

Textured objects get a crop of a real photograph shipped with scikit-image
(``skimage.data``); less-textured ones a near-uniform albedo with a faint
low-frequency variation.
"""

from __future__ import annotations

import numpy as np

PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "immunohistochemistry", "hubble_deep_field", "colorwheel",
          "retina")
GRAY_PHOTOS = ("brick", "gravel", "camera", "coins", "text", "page")  # high-contrast ones only
BACKGROUNDS = ("coffee", "rocket", "camera", "brick", "stereo_motorcycle")
#: RGB skin tones (light to dark)
SKIN_TONES = ((236, 188, 160), (224, 172, 138), (198, 146, 110), (170, 118, 84), (130, 88, 60), (96, 64, 44))
#: distinctive sleeve colours, as in the SHOWMe capture
SLEEVE_COLORS = ((30, 160, 60), (200, 40, 140), (30, 90, 200), (240, 120, 20))


def _photo(name: str) -> np.ndarray:
    import warnings

    import skimage.data

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        img = getattr(skimage.data, name)()
    if isinstance(img, tuple):
        img = img[0]
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    return img[..., :3].astype(np.uint8)


def _resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.fromarray(img).resize((w, h), Image.BILINEAR))


def textured_albedo(rng: np.random.Generator, size: int = 512) -> tuple[np.ndarray, str]:
    """A ``size x size x 3`` crop of a real photograph (colour, or grey tinted), and its name."""
    pool = PHOTOS + GRAY_PHOTOS
    name = pool[int(rng.integers(len(pool)))]
    img = _photo(name)
    h, w = img.shape[:2]
    c = int(min(h, w) * rng.uniform(0.6, 1.0))
    y, x = int(rng.integers(0, h - c + 1)), int(rng.integers(0, w - c + 1))
    crop = _resize(img[y:y + c, x:x + c], size, size).astype(np.float64)
    if name in GRAY_PHOTOS:
        crop = crop * rng.uniform(0.5, 1.0, 3)[None, None] + rng.uniform(0, 60, 3)[None, None]
    return np.clip(crop, 0, 255).astype(np.uint8), name


def uniform_albedo(rng: np.random.Generator, size: int = 64) -> tuple[np.ndarray, str]:
    """A near-uniform colour with a +-3% low-frequency variation (the less-textured class)."""
    base = rng.uniform(40, 230, 3)
    yy, xx = np.mgrid[0:size, 0:size] / size
    wave = 1 + 0.03 * np.sin(2 * np.pi * (xx * rng.uniform(0.5, 1.5) + yy * rng.uniform(0.5, 1.5)))
    img = base[None, None] * wave[..., None]
    return np.clip(img, 0, 255).astype(np.uint8), "uniform"


def background_image(rng: np.random.Generator, width: int, height: int) -> tuple[np.ndarray, str]:
    """A real photograph resized to the frame, or a plain wall colour (one in three)."""
    if rng.random() < 1 / 3:
        col = rng.uniform(60, 200, 3)
        img = np.broadcast_to(col, (height, width, 3))
        return np.clip(img, 0, 255).astype(np.uint8).copy(), "plain"
    name = BACKGROUNDS[int(rng.integers(len(BACKGROUNDS)))]
    img = _photo(name)
    h, w = img.shape[:2]
    target = width / height
    if w / h > target:
        cw = int(h * target)
        x = int(rng.integers(0, w - cw + 1))
        img = img[:, x:x + cw]
    else:
        ch = int(w / target)
        y = int(rng.integers(0, h - ch + 1))
        img = img[y:y + ch]
    img = _resize(img, width, height).astype(np.float64) * rng.uniform(0.6, 1.0)
    return np.clip(img, 0, 255).astype(np.uint8), name
