"""The mask sources by name and the chain ``auto`` follows."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from showme.data import open_sequence
from showme.errors import ShowmeError
from showme.masks import MASK_SOURCES, SOURCES, MaskSource


def test_every_mask_setting_but_auto_is_a_registered_source():
    assert set(SOURCES) == set(MASK_SOURCES) - {"auto"}


def test_auto_takes_the_first_source_the_sequence_has(full_seq, tmp_path):
    seq = open_sequence(full_seq)
    own = MaskSource(seq)
    assert own.source == "sequence"
    f = seq.frame_ids[0]
    np.testing.assert_array_equal(own(f), np.isin(seq.mask(f), (1, 2)))  # hand and object, not the arm
    no_masks = tmp_path / "no_masks"
    shutil.copytree(full_seq, no_masks, ignore=shutil.ignore_patterns("masks"))
    assert MaskSource(open_sequence(no_masks)).source == "depth"
    bare = tmp_path / "bare"
    shutil.copytree(full_seq, bare, ignore=shutil.ignore_patterns("masks", "depth"))
    with pytest.raises(ShowmeError) as e:
        MaskSource(open_sequence(bare), "depth")
    assert "no depth and no seg/ folder" in e.value.one_line() and "--masks background" in e.value.one_line()
    with pytest.raises(ShowmeError, match="no masks/ folder"):
        MaskSource(open_sequence(bare), "sequence")
    assert MaskSource(open_sequence(bare), "none")(f) is None
    with pytest.raises(ShowmeError, match="unknown mask source 'magic'"):
        MaskSource(seq, "magic")


def test_the_background_source_says_which_sleeve_colour_it_removed(hand_seq):
    given = MaskSource(open_sequence(hand_seq), "background", sleeve_rgb=[30, 160, 60])
    assert given.source == "background" and given.sleeve_rgb == [30.0, 160.0, 60.0]
    assert MaskSource(open_sequence(hand_seq), "sequence").sleeve_rgb is None


def test_the_sleeve_shades_setting_reaches_the_background_model_and_takes_sleeve_away(hand_seq):
    from showme.masks.background import SLEEVE_CHROMA_TOL

    seq = open_sequence(hand_seq)
    plain = MaskSource(seq, "background")
    shades = MaskSource(seq, "background", sleeve_shades=True)
    assert plain.impl.model.sleeve_chroma_tol == 0.0
    assert shades.impl.model.sleeve_chroma_tol == SLEEVE_CHROMA_TOL
    # the same background and sleeve colour; the shades' rule only takes pixels away, and on this coloured
    # sleeve it takes some, while the GT hand-object stays covered as well as before
    np.testing.assert_array_equal(plain.sleeve_rgb, shades.sleeve_rgb)
    gt = MaskSource(seq, "sequence")
    fewer, kept = [], []
    for fid in seq.frame_ids[::8]:
        a, b, g = plain(fid), shades(fid), gt(fid)
        fewer.append(int(a.sum()) - int(b.sum()))
        kept.append((b & g).sum() / max(1, (a & g).sum()))
    assert max(fewer) > 0 and min(fewer) >= 0
    assert min(kept) > 0.97


def test_a_method_run_inside_another_takes_every_mask_setting():
    from showme.decompose import DecomposeSettings
    from showme.poses.hand import DetectionSettings
    from showme.poses.hybrid import HybridSettings
    from showme.poses.sfm import SfmSettings

    for cls in (HybridSettings, SfmSettings, DecomposeSettings):
        conf = cls.from_dict({"masks": "background", "sleeve_rgb": [30, 160, 60], "sleeve_shades": True})
        inner = DetectionSettings.from_dict(conf.mask_settings())
        assert (inner.masks, inner.sleeve_rgb, inner.sleeve_shades) == ("background", [30, 160, 60], True), cls
    # off, the detections' cache key is the one made before the setting existed
    assert "sleeve_shades" not in DetectionSettings.from_dict(DecomposeSettings().mask_settings()).detection()
