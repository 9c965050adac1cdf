import numpy as np
import trimesh

from showme.data import open_sequence
from showme.data.masks import render_frame_labels, splat_cloud_labels


def test_splatted_cloud_silhouette_matches_the_ray_cast_one(full_seq):
    seq = open_sequence(full_seq)
    ho = seq.ho_mesh().mesh
    pts, _ = trimesh.sample.sample_surface(ho, 60000, seed=0)
    for fid in [f for f in seq.frame_ids if seq.gt_pose(f) is not None][:3]:
        ref = render_frame_labels(seq, fid, ho) > 0
        got = splat_cloud_labels(seq, fid, pts, radius_px=1) > 0
        iou = (ref & got).sum() / (ref | got).sum()
        recall = (ref & got).sum() / ref.sum()
        assert iou > 0.7 and recall > 0.95, (fid, iou, recall)  # small 160x90 frames: a 1-px ring costs IoU
        assert set(np.unique(splat_cloud_labels(seq, fid, pts))) <= {0, 2}
