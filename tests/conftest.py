"""Shared fixtures: small release-layout datasets written by the tests themselves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="session")
def release_root(tmp_path_factory) -> Path:
    """``SHOWMe/`` with one sequence in release quirks: mm meshes, a missing pose, a pose
    without a frame, indices from 3, depth in the separate ``SHOWMe_depth`` tree, no extras."""
    from showme.data.fixture import FixtureConfig, write_fixture_sequence

    base = tmp_path_factory.mktemp("release")
    root = base / "SHOWMe"
    write_fixture_sequence(root, "20220705173214", FixtureConfig(
        num_frames=6, first_index=3, missing_pose=(2,), mesh_units="mm", depth="release",
        masks=False, joints=False, meta=False))
    return root


@pytest.fixture(scope="session")
def full_seq(tmp_path_factory) -> Path:
    """A sequence with every extra (masks, depth beside the RGB, joints, meta), metre meshes."""
    from showme.data.fixture import FixtureConfig, write_fixture_sequence

    base = tmp_path_factory.mktemp("full")
    return write_fixture_sequence(base / "data", "20230101000000", FixtureConfig(
        num_frames=8, first_index=0, missing_pose=(5,), mesh_units="m", depth="beside"))


@pytest.fixture(scope="session")
def hand_seq(tmp_path_factory):
    """A 640x360 sequence whose hand is well visible (a cube held in a use grasp), 40 frames."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=40, width=640, height=360, seed=11, depth_noise=False,
                      specs=[SequenceSpec("cube", "textured", "use", skin_tone=1, sleeve_color=0)])
    return generate_dataset(tmp_path_factory.mktemp("hand_seq"), cfg)[0]


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
