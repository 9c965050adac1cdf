import json
import re

import pytest

from showme.demo import run_demo


@pytest.mark.slow
def test_demo_runs_the_pipeline_and_writes_the_report(tmp_path):
    res = run_demo(tmp_path / "out", frames=24)
    saved = json.loads((tmp_path / "out" / "demo_results.json").read_text())
    assert saved["sequence"] == res["sequence"]
    assert (tmp_path / "out" / "contact_sheet.png").is_file()
    assert (tmp_path / "out" / "run" / "results.sqlite").is_file()
    # stage 1: every method ran and was scored; the hybrid has a pose for every frame
    assert set(res["poses"]) == {"gt", "sfm", "hand-fixed", "hybrid"}
    assert res["poses"]["hybrid"]["Detection (%)"] == 100.0 and res["poses"]["gt"]["Rot. err. (°)"] < 1e-6
    assert res["poses"]["hand-fixed"]["MPJPE (mm)"] is not None  # the detector's keypoints were scored
    # stage 2: the visual hull from every pose source and the best route, sdf from the hybrid's poses, scored
    assert set(res["recon"]) == {"gt+vh", "sfm+vh", "hand-fixed+vh", "hybrid+vh", "hybrid+sdf"}
    assert 30 < res["recon"]["gt+vh"]["F@5mm (%)"] <= 100
    # sdf from the hybrid's poses: 81.3 measured (2026-12-23, 500 + 700 iterations; 80.8 with 1000 + 1000), above the
    # visual hull from the same poses (60.6)
    assert 70 < res["recon"]["hybrid+sdf"]["F@5mm (%)"] <= 100
    assert res["recon"]["hybrid+sdf"]["F@5mm (%)"] > res["recon"]["hybrid+vh"]["F@5mm (%)"] + 10
    assert res["headline"]["route"] == "hybrid+sdf"
    assert res["headline"]["F@5mm (%)"] == res["recon"]["hybrid+sdf"]["F@5mm (%)"]
    # the HTML report exists with its tables and images
    page = (tmp_path / "out" / "run" / "report" / "index.html").read_text()
    assert 'id="table2"' in page and 'id="table3"' in page
    assert len(re.findall(r"<img src=", page)) >= 2 + 1 + 5
