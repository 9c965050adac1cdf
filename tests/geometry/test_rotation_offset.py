"""The robust rotation offset between two sets of camera rotations (SfM model against the hand)."""

import numpy as np

from showme.geometry.rotations import geodesic_distance, robust_rotation_offset, rotvec_to_matrix


def test_offset_is_recovered_and_the_outliers_are_left_out():
    rng = np.random.default_rng(3)
    O = rotvec_to_matrix(np.array([0.3, -0.8, 0.5]))  # model frame -> reference frame
    ref = rotvec_to_matrix(rng.normal(scale=1.0, size=(40, 3)))
    noise = rotvec_to_matrix(rng.normal(scale=np.deg2rad(2.0), size=(40, 3)))
    # a model's camera rotation: the reference camera's, seen from the model's object frame, with noise
    model = noise @ ref @ O
    model[[5, 17]] = rotvec_to_matrix(np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 2.5]]))  # two wrong frames
    est, kept, dev = robust_rotation_offset(model, ref)
    assert np.rad2deg(geodesic_distance(est, O)) < 1.0
    assert not kept[5] and not kept[17] and kept.sum() == 38
    assert dev[5] > 40 and dev[17] > 40 and np.median(dev[kept]) < 5.0
    # dev is the angle between the model's rotation turned into the reference frame and the reference's
    turned = model @ est.T
    assert np.allclose(dev, np.rad2deg(geodesic_distance(turned, ref)), atol=1e-6)


def test_too_few_frames_to_drop_keeps_them_all():
    ref = rotvec_to_matrix(np.array([[0.1, 0, 0], [0, 0.2, 0], [0, 0, 0.3], [0.2, 0.2, 0]]))
    model = ref.copy()
    model[0] = rotvec_to_matrix(np.array([1.5, 0.0, 0.0]))
    _, kept, _ = robust_rotation_offset(model, ref, min_kept=4)
    assert kept.all()  # dropping the wrong one would leave fewer than min_kept
