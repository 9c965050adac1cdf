"""The reuse rule: the settings digest that names cached results, the settings comparison, the caches."""

import numpy as np

from showme.reuse import cache_path, cached, same_settings, settings_digest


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


def test_same_settings_is_the_digest_comparison():
    a = {"method": "sfm", "conf": {"overlap": 12, "features": "sift"}}
    b = {"conf": {"features": "sift", "overlap": 12}, "method": "sfm"}
    assert same_settings(a, b) and settings_digest(a) == settings_digest(b)
    assert not same_settings(a, {**a, "conf": {"overlap": 13, "features": "sift"}})


def test_cache_is_computed_once_then_read_and_a_corrupt_file_is_computed_again(tmp_path):
    calls = []

    def compute():
        calls.append(1)
        return np.arange(5.0)

    def load(p):
        return np.load(p)

    def save(v, p):
        np.save(p, v)

    path = cache_path(tmp_path, "odometry", {"seq": "x", "frames": [1, 2]}, ".npy")
    assert path.name == f"odometry_{settings_digest({'seq': 'x', 'frames': [1, 2]}, 12)}.npy"
    np.testing.assert_array_equal(cached(path, compute, load, save), np.arange(5.0))
    np.testing.assert_array_equal(cached(path, compute, load, save), np.arange(5.0))
    assert len(calls) == 1 and path.is_file()
    path.write_bytes(b"not an array")  # cut short or of another version
    np.testing.assert_array_equal(cached(path, compute, load, save), np.arange(5.0))
    assert len(calls) == 2
    np.testing.assert_array_equal(np.load(path), np.arange(5.0))  # rewritten whole
    assert cached(None, compute, load, save) is not None and len(calls) == 3  # no cache: computed
