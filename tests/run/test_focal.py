"""Which focal length a video without intrinsics gets: the default, or SfM's when it is better constrained."""

from showme.run.focal import DEFAULT_FOCAL_REL_STD, choose_focal

F_DEF = 457.0  # the 70-degree default of a 640-px-wide video


def test_a_well_constrained_sfm_focal_length_near_the_default_replaces_it():
    c = choose_focal(F_DEF, 430.0, 431.0, (2.0, 2.0))
    assert c.from_sfm and (c.fx, c.fy) == (430.0, 431.0)
    assert "better constrained" in c.verdict


def test_a_wide_angle_camera_far_from_the_default_is_taken_when_sfm_pins_it_down():
    # the test video's camera of tests/run/test_run.py: 236 px true, SfM 270 px, the default 343 px (45% off)
    c = choose_focal(343.0, 270.0, 271.0, (3.0, 3.0))
    assert c.from_sfm


def test_the_default_stays_when_sfm_is_not_better_constrained():
    weak = 0.6 * DEFAULT_FOCAL_REL_STD * F_DEF  # over half the default's own deviation
    c = choose_focal(F_DEF, 440.0, 440.0, (weak, weak))
    assert not c.from_sfm and (c.fx, c.fy) == (F_DEF, F_DEF) and "not better constrained" in c.verdict


def test_the_default_stays_when_sfm_gives_no_uncertainty():
    c = choose_focal(F_DEF, 440.0, 440.0, None)
    assert not c.from_sfm and "no uncertainty" in c.verdict


def test_the_default_stays_when_sfm_disagrees_with_itself_or_with_the_default():
    # fx and fy 5% apart with 0.5% deviations
    c = choose_focal(F_DEF, 440.0, 462.0, (2.0, 2.0))
    assert not c.from_sfm and "disagree" in c.verdict
    # bench_run.py's video: SfM 29% over the default, however sure of itself
    c = choose_focal(F_DEF, 1.29 * F_DEF, 1.29 * F_DEF, (1.0, 1.0))
    assert not c.from_sfm and "+29% from the default" in c.verdict
