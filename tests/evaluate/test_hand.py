import pytest

from showme.evaluate.hand import evaluate_hand
from showme.geometry.rotations import rotation_about_axis


def hand(rng):
    return rng.normal(0, 0.04, (21, 3)) + [0, 0, 0.5]


def test_translated_hand_has_zero_mpjpe(rng):
    gt = {f"{k:010d}": hand(rng) for k in range(5)}
    pred = {f: J + [0.1, -0.05, 0.2] for f, J in gt.items()}
    r = evaluate_hand(pred, gt)
    assert r["mpjpe_mm"] == pytest.approx(0, abs=1e-9) and r["pck_30mm"] == 100.0
    assert r["auc_0_100mm"] == 100.0 and r["detection_rate"] == 100.0


def test_pa_mpjpe_removes_rotation_and_scale(rng):
    gt = {"0000000000": hand(rng)}
    R = rotation_about_axis([1, 1, 0], 0.6)
    pred = {"0000000000": 1.3 * gt["0000000000"] @ R.T}
    r = evaluate_hand(pred, gt)
    assert r["pa_mpjpe_mm"] == pytest.approx(0, abs=1e-6) and r["mpjpe_mm"] > 10


def test_known_error_pck_and_detection(rng):
    gt = {f"{k:010d}": hand(rng) for k in range(4)}
    pred = {}
    for f, J in gt.items():
        P = J.copy()
        P[1:] += [0.0195, 0, 0]  # every joint but the wrist off by 19.5 mm (root-aligned)
        pred[f] = P
    pred["0000000003"] = None
    r = evaluate_hand(pred, gt)
    assert r["mpjpe_mm"] == pytest.approx(19.5 * 20 / 21)
    assert r["pck_curve"]["19"] == pytest.approx(100 / 21) and r["pck_curve"]["20"] == 100.0
    assert r["detection_rate"] == 75.0 and r["num_detected"] == 3


def test_no_detection_at_all(rng):
    r = evaluate_hand({}, {"0000000000": hand(rng)})
    assert r["detection_rate"] == 0.0 and r["mpjpe_mm"] is None and r["pck_30mm"] == 0.0
