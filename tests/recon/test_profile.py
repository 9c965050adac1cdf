"""The loop profile of the optimised methods: off by default, every part timed when asked, same mesh."""

import time

import numpy as np

from showme.recon.base import get_method
from showme.recon.profile import PARTS, Profile


def test_sections_sum_their_time_only_when_enabled():
    on, off = Profile(enabled=True), Profile(enabled=False)
    for _ in range(3):
        for p in (on, off):
            with p.section("loss"):
                time.sleep(0.01)
    assert 0.03 <= on.table()["loss"] < 0.2
    assert off.table() == {}


def test_sdf_profile_times_every_part_and_changes_nothing(sphere_views, monkeypatch):
    conf = {"stages": [[32, 30, 0.0]], "rays": 256, "log_every": 1000, "fine_samples": 8, "refine_poses": False}
    plain = get_method("sdf", conf).reconstruct(sphere_views, None)
    assert "profile_s" not in plain.info
    monkeypatch.setenv("SHOWME_PROFILE", "1")
    timed = get_method("sdf", conf).reconstruct(sphere_views, None)
    table = timed.info["profile_s"]
    assert list(table) == [p for p in PARTS if p in table] and set(table) == set(PARTS)
    assert all(v >= 0 for v in table.values())
    assert sum(table.values()) <= timed.info["seconds_optimising"] + 1.0
    np.testing.assert_allclose(timed.mesh.vertices, plain.mesh.vertices)  # the clock only: the same surface
