"""Labelling cues, contacts, the watertight object and the evaluation's contact counts on known answers."""

import numpy as np

from showme.decompose.contacts import fingers_in_contact, hand_contacts
from showme.decompose.labels import LabelConfig, colour_odds, geometry_odds, mask_odds
from showme.evaluate.decompose import contact_counts


def test_geometry_odds_change_sign_at_the_margin():
    cfg = LabelConfig(hand_margin_m=0.004)
    odds = geometry_odds(np.array([0.0, 0.0035, 0.0045, 0.05]), cfg)
    assert odds[0] > odds[1] > 0 > odds[2] > odds[3] == -cfg.max_geometry_odds


def test_mask_odds_follow_the_votes_and_stay_even_unseen():
    cfg = LabelConfig()
    votes = np.array([[0.9, 0.1], [0.1, 0.9], [0.0, 0.0]])
    odds = mask_odds(votes, np.array([10.0, 10.0, 0.0]), cfg)
    assert odds[0] > 1 and odds[1] < -1 and odds[2] == 0


def test_colour_odds_tell_skin_from_the_object():
    rng = np.random.default_rng(0)
    skin = np.clip(rng.normal([220, 170, 140], 8, (300, 3)), 0, 255)
    obj = np.clip(rng.normal([40, 80, 200], 8, (300, 3)), 0, 255)
    colours = np.concatenate([skin, obj])
    sure_hand = np.r_[np.ones(300, bool), np.zeros(300, bool)]
    sure_hand[250:300] = False  # some vertices the geometry is not sure of are scored too
    sure_obj = np.r_[np.zeros(300, bool), np.ones(250, bool), np.zeros(50, bool)]
    odds = colour_odds(colours, np.ones(600, bool), sure_hand, sure_obj, LabelConfig())
    # a colour in a bin no training vertex fell in has even odds (0), never the wrong sign
    assert np.all(odds[250:300] >= 0) and np.mean(odds[250:300] > 0) > 0.8
    assert np.all(odds[550:] <= 0) and np.mean(odds[550:] < 0) > 0.8


def test_contacts_of_regions_near_a_plane():
    plane = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 101), np.linspace(-0.05, 0.05, 101), [0.0]), -1).reshape(-1, 3)
    V = np.array([[0, 0, 0.002], [0.01, 0, 0.003], [0, 0, 0.02], [0, 0.01, 0.03]])
    regions = {"index": np.array([1, 1, 0, 0], bool), "thumb": np.array([0, 0, 1, 0], bool),
               "palm": np.array([0, 0, 0, 1], bool)}
    c = hand_contacts(V, regions, plane)
    assert c["index"]["in_contact"] and not c["thumb"]["in_contact"] and not c["palm"]["in_contact"]
    assert abs(c["index"]["distance_mm"] - 2.0) < 1e-6 and abs(c["thumb"]["distance_mm"] - 20.0) < 1e-6
    assert all(abs(p[2]) < 1e-9 for p in c["index"]["points"]) and c["index"]["points"]
    assert fingers_in_contact(c) == ["index"]


def test_contact_counts():
    assert contact_counts(["index", "thumb"], ["index", "middle"]) == {"tp": 1, "fp": 1, "fn": 1, "tn": 2}


def test_watertight_object_closes_an_open_sphere():
    import trimesh

    from showme.decompose.object_fill import watertight_object

    s = trimesh.creation.icosphere(subdivisions=5, radius=0.04)
    keep = s.vertices[:, 2] < 0.025  # a cap cut away, as a hand would hide it
    res, info = watertight_object(s.vertices[keep], s.vertex_normals[keep])
    assert info["watertight"] and res.is_watertight
    # closed over the missing cap (its volume is 9% of the ball's) and on the sphere where it was seen
    assert 0.9 * s.volume < res.volume < 1.1 * s.volume
    seen = res.vertices[:, 2] < 0.02
    r = np.linalg.norm(res.vertices[seen], axis=1)
    assert np.median(np.abs(r - 0.04)) < 0.001


def test_hand_model_regions_cover_fingers_and_palm():
    from showme.annotate.hand_models import AnnyHandModel

    regions = AnnyHandModel().regions()
    assert set(regions) == {"thumb", "index", "middle", "ring", "little", "palm"}
    total = sum(m.astype(int) for m in regions.values())
    assert total.max() == 1 and all(m.sum() > 20 for m in regions.values())


def test_a_left_hand_is_fitted_as_the_mirror_image_of_the_right():
    import torch

    from showme.annotate.hand_models import AnnyHandModel
    from showme.decompose.hand_fit import placed_hand
    from showme.decompose.pipeline import DecomposeSettings, _keypoint_fit
    from showme.geometry.rotations import rotation_about_axis

    model = AnnyHandModel()
    pose = torch.zeros(model.pose_size, dtype=torch.float64)
    pose[3:6] = torch.tensor([0.0, 0.0, 0.6], dtype=torch.float64)  # one bent joint
    with torch.no_grad():
        _, kp = model.forward(pose, torch.zeros(model.shape_size, dtype=torch.float64))
    R = rotation_about_axis([0.3, 1.0, 0.2], 0.8)
    right = kp.numpy() @ R.T + [0.02, -0.01, 0.4]
    left = right * [-1.0, 1.0, 1.0]  # the same hand seen in a mirror: a left hand
    params, rmse = _keypoint_fit(model, left, DecomposeSettings(hand="left"))
    _, fitted = placed_hand(model, params, mirror=True)
    assert rmse < 0.002 and np.abs(fitted - left).max() < 0.004
