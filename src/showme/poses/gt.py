"""``gt``: the sequence's ground-truth poses (oracle runs)."""

from __future__ import annotations

from showme.data.poses_file import PosesFile
from showme.data.sequence import Sequence
from showme.errors import ShowmeError
from showme.poses.base import PoseMethod, register


@register
class GroundTruth(PoseMethod):
    name = "gt"
    summary = "the sequence's ground-truth poses (oracle runs)"
    metric_scale = True

    def estimate(self, seq: Sequence, work_dir=None) -> PosesFile:
        gt = seq.gt_poses()
        if not gt:
            raise ShowmeError("the sequence has no GT poses", seq.path / "icp_res", "use an estimating method")
        pf = seq.gt_poses_file()
        pf.settings = {"method": "gt"}
        return pf
