"""Where an optimised reconstruction spends its time: wall seconds per part of the loop.

Off unless the environment says ``SHOWME_PROFILE=1`` (``benchmarks/bench_recon.py --profile`` sets
it): the parts cost nothing then, and the results are the same either way (the timer only reads the
clock, after a CUDA synchronisation when the device is a GPU, so that each part's kernels count in
it). The totals go into the mesh record's ``info.profile_s``.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict
from contextlib import contextmanager

#: the parts, in the order of an iteration (and the set-up before and the mesh after the loop)
PARTS = ("setup (views, hull)", "rays", "window (marching)", "field and colour", "loss", "regularisers",
         "backward", "optimiser", "mesh extraction")


def profiling_enabled() -> bool:
    return os.environ.get("SHOWME_PROFILE", "") not in ("", "0")


class Profile:
    """Summed wall seconds per named part (``section``); with ``enabled`` false every section is free."""

    def __init__(self, enabled: bool | None = None, cuda: bool = False):
        self.enabled = profiling_enabled() if enabled is None else enabled
        self.cuda = cuda  # synchronise around each section (set once the device is known)
        self.seconds: dict[str, float] = defaultdict(float)

    def _sync(self) -> None:
        if self.cuda:
            import torch

            torch.cuda.synchronize()

    @contextmanager
    def section(self, name: str):
        if not self.enabled:
            yield
            return
        self._sync()
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self._sync()
            self.seconds[name] += time.perf_counter() - t0

    def table(self) -> dict[str, float]:
        """``{part: seconds}`` in :data:`PARTS` order (parts never timed left out), rounded to ms."""
        order = {p: k for k, p in enumerate(PARTS)}
        return {k: round(v, 3) for k, v in sorted(self.seconds.items(), key=lambda kv: order.get(kv[0], len(PARTS)))}
