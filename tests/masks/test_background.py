"""The static-background model's sleeve removal: a coloured sleeve's shades go with it, skin stays."""

import numpy as np

from showme.masks.background import SLEEVE_CHROMA_TOL, BackgroundModel, sleeve_like

BLUE_SLEEVE = np.array([30.0, 90.0, 200.0])
SKIN = np.array([200.0, 150.0, 120.0])


def _pixels(colours) -> np.ndarray:
    return np.asarray(colours, np.float32).reshape(1, -1, 3)


def test_a_coloured_sleeves_shades_are_sleeve_and_skin_is_not():
    shades = [np.clip(BLUE_SLEEVE * f, 0, 255) for f in (0.35, 0.5, 0.7, 1.0, 1.2)]
    assert sleeve_like(_pixels(shades), BLUE_SLEEVE, 45.0).all()
    # by the RGB distance alone only the sleeve's own shade and its neighbour are sleeve
    assert sleeve_like(_pixels(shades), BLUE_SLEEVE, 45.0, chroma_tol=0.0).tolist() == [[False, False, False, True, True]]
    skin = [SKIN * f for f in (0.4, 0.7, 1.0, 1.2)] + [np.array([130.0, 88.0, 60.0])]
    assert not sleeve_like(_pixels(skin), BLUE_SLEEVE, 45.0).any()
    # too dark or too bright for a shade of the sleeve, although of its chromaticity
    assert not sleeve_like(_pixels([BLUE_SLEEVE * 0.2]), BLUE_SLEEVE, 20.0).any()


def test_a_grey_sleeve_is_matched_by_its_colour_alone():
    grey = np.array([120.0, 120.0, 120.0])
    got = sleeve_like(_pixels([grey, grey * 0.5, SKIN]), grey, 45.0)
    assert got.tolist() == [[True, False, False]]


def _frame(h=120, w=160, seed=0):
    """A textured static background, a skin disc (the hand) and a blue cylinder (the sleeve) from the
    bottom border to it, lit from the left: its right side at a third of its colour."""
    rng = np.random.default_rng(seed)
    bg = np.clip(rng.normal([170, 120, 160], 12, (h, w, 3)), 0, 255).astype(np.float32)
    img = bg.copy()
    yy, xx = np.mgrid[:h, :w]
    hand = (yy - 50) ** 2 + (xx - 80) ** 2 <= 18 ** 2
    sleeve = (np.abs(xx - 80) <= 12) & (yy > 60) & ~hand
    shade = 1.0 - 0.65 * np.clip((xx - 68) / 24.0, 0, 1)  # 1 on the lit side, 0.35 on the other
    img[sleeve] = BLUE_SLEEVE * shade[sleeve][:, None]
    img[hand] = SKIN
    return np.clip(img, 0, 255).astype(np.uint8), bg, hand, sleeve


def test_the_background_mask_leaves_the_shaded_sleeve_out():
    rgb, bg, hand, sleeve = _frame()
    model = BackgroundModel(bg, BLUE_SLEEVE.astype(np.float32), refine=False,
                            sleeve_chroma_tol=SLEEVE_CHROMA_TOL)
    m = model.mask(rgb)
    assert not (m & sleeve).any()
    assert (m & hand).sum() / (m | hand).sum() > 0.95
    model.sleeve_chroma_tol = 0.0  # the default, the RGB distance alone: the sleeve's dark side stays
    assert (model.mask(rgb) & sleeve).sum() > 0.2 * sleeve.sum()
    assert BackgroundModel(bg, BLUE_SLEEVE.astype(np.float32)).sleeve_chroma_tol == 0.0
