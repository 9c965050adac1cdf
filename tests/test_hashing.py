"""The settings digest that names cached results."""

import numpy as np

from showme.hashing import settings_digest


def test_digest_is_a_known_stable_value_independent_of_key_order():
    a = {"method": "sfm", "frames": ["0000000000", "0000000001"], "overlap": 12}
    b = {"overlap": 12, "frames": ["0000000000", "0000000001"], "method": "sfm"}
    # a fixed answer: cache file names written by one version must be found by the next
    assert settings_digest(a) == "b284b07ec2574ee4df4df21282f747ceb91ce218"
    assert settings_digest(b) == settings_digest(a)
    assert settings_digest(a, 12) == settings_digest(a)[:12]


def test_digest_changes_with_any_setting_and_accepts_non_json_values():
    base = {"method": "sfm", "overlap": 12}
    assert settings_digest({**base, "overlap": 13}) != settings_digest(base)
    assert settings_digest([base, "previous"]) != settings_digest(["previous", base])
    # values JSON cannot hold are digested by their text, not refused
    assert settings_digest({"x": np.float32(1.5)}) == settings_digest({"x": "1.5"})
