import shutil

import numpy as np

from showme.data.layout import frame_id
from showme.data.validate import validate_path


def test_clean_sequence_has_no_problems(full_seq):
    (rep,) = validate_path(full_seq)
    assert rep.ok, rep.problems
    assert any("without a pose" in n for n in rep.notes)


def test_every_problem_is_listed_with_its_file(full_seq, tmp_path):
    seq = tmp_path / "bad"
    shutil.copytree(full_seq, seq)
    (seq / "rgb" / f"{frame_id(1)}.png").write_bytes(b"\x89PNG truncated")
    (seq / "icp_res" / frame_id(2) / "f_trans.txt").write_text("1 2 3")
    from PIL import Image

    Image.fromarray(np.zeros((10, 10), np.uint8)).save(seq / "masks" / f"{frame_id(3)}.png")
    Image.fromarray(np.full((90, 160), 9, np.uint8)).save(seq / "masks" / f"{frame_id(4)}.png")
    (seq / "gt_mesh" / "ho" / "homesh.obj").write_text("")
    (seq / "meta.json").write_text("{oops")
    (rep,) = validate_path(seq)
    files = {f for f, _ in rep.problems}
    for expected in (seq / "rgb" / f"{frame_id(1)}.png", seq / "icp_res" / frame_id(2) / "f_trans.txt",
                     seq / "masks" / f"{frame_id(3)}.png", seq / "masks" / f"{frame_id(4)}.png",
                     seq / "gt_mesh" / "ho" / "homesh.obj", seq / "meta.json"):
        assert str(expected) in files, (expected, rep.problems)
    assert all("\n" not in m for _, m in rep.problems)
