"""A small benchmark dataset: three fixture sequences, one of them with every mask empty (its
reconstructions fail), and the grid settings the tests share."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from showme.bench.grid import BenchConfig

BAD_SEQ = "20230101000002"


@pytest.fixture(scope="session")
def bench_data(tmp_path_factory) -> Path:
    from showme.data.fixture import FixtureConfig, write_fixture_sequence

    root = tmp_path_factory.mktemp("bench") / "data"
    for i in range(3):
        write_fixture_sequence(root, f"2023010100000{i}", FixtureConfig(
            num_frames=8, first_index=0, missing_pose=(), extra_pose=False, depth="none", seed=i,
            turn_deg=300.0 - 40 * i))
    for m in (root / BAD_SEQ / "masks").iterdir():  # every mask empty: stage 2 must fail on it
        Image.fromarray(np.zeros_like(np.asarray(Image.open(m)))).save(m)
    return root


def small_config(data: Path, **kw) -> BenchConfig:
    base = dict(poses=["gt", "hand-fixed"], recon=["vh"], recon_conf={"vh": {"resolution": 48}},
                eval_samples=20_000)
    base.update(kw)
    return BenchConfig(str(data), **base)


TIMING_KEYS = {"seconds", "recon_seconds", "method_info"}


def comparable(rows: list[dict]) -> dict:
    """cell id -> (status, error, metrics without timings): what two equivalent runs must share."""
    return {r["cell_id"]: (r["status"], r["error"], r["settings_hash"],
                           {k: v for k, v in r["metrics"].items() if k not in TIMING_KEYS}) for r in rows}
