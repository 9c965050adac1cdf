"""`showme view`: the 3D scene of one sequence (built on a real viser server, no browser)."""

from __future__ import annotations

import random
import sys

import numpy as np
import pytest

from showme.bench.runner import run_bench
from showme.errors import ShowmeError

from .conftest import small_config

SEQ = "20230101000000"


@pytest.fixture(scope="module")
def run_dir(bench_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("view_run")
    run_bench(small_config(bench_data, sequences=[SEQ]), out, executor="inline", live=False)
    return out


def test_scene_has_scan_meshes_cameras_and_keypoints(run_dir):
    viser = pytest.importorskip("viser")
    from showme.data.fixture import fixture_shapes
    from showme.report.viewer import build_scene

    server = viser.ViserServer(host="127.0.0.1", port=random.randint(20000, 40000), verbose=False)
    try:
        scene = build_scene(server, run_dir, SEQ)
        assert scene.meshes == ["/gt_scan", "/recon/gt_vh"]  # the hand-fixed reconstruction failed: not shown
        assert len(scene.cameras["gt"]) == 8 and len(scene.frames) == 8
        # the grasp is rigid: in the object frame the GT keypoints are the fixture's, at every frame
        *_, joints_obj = fixture_shapes()
        first = scene.keypoint_positions["gt"].copy()
        np.testing.assert_allclose(first, joints_obj, atol=1e-6)
        scene.show_frame(5)
        np.testing.assert_allclose(scene.keypoint_positions["gt"], first, atol=1e-6)
        assert scene.keypoint_positions["detector"].shape == (0, 3)  # MediaPipe finds no capsule hand
    finally:
        server.stop()


def test_unknown_sequence_and_missing_viser(run_dir, monkeypatch):
    viser = pytest.importorskip("viser")
    from showme.report.viewer import build_scene, serve

    server = viser.ViserServer(host="127.0.0.1", port=random.randint(20000, 40000), verbose=False)
    try:
        with pytest.raises(ShowmeError, match="not in this run"):
            build_scene(server, run_dir, "19990101000000")
    finally:
        server.stop()
    monkeypatch.setitem(sys.modules, "viser", None)
    with pytest.raises(ShowmeError, match=r"showme\[view\]"):
        serve(run_dir, SEQ)
