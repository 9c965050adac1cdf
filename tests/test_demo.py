import json

from showme.demo import run_demo


def test_demo_runs_and_reports(tmp_path):
    res = run_demo(tmp_path / "out", frames=24)
    saved = json.loads((tmp_path / "out" / "demo_results.json").read_text())
    assert saved["sequence"] == res["sequence"]
    assert (tmp_path / "out" / "contact_sheet.png").is_file()
    assert (tmp_path / "out" / "estimates" / res["sequence"] / "joints_mediapipe-pnp.json").is_file()
    # the real stage-1 methods ran and were scored; the hybrid has a pose for every frame
    assert set(res["poses"]) == {"sfm", "hand-fixed", "hybrid"}
    assert res["poses"]["hybrid"]["detection_rate"] == 100.0
    assert res["poses"]["sfm"]["detection_rate"] > 50
    assert 80 < res["recon"]["fscore_5mm"] <= 100 and res["recon_icp_from_displaced"]["fscore_5mm"] > 80
    assert 0 <= res["hand"]["detection_rate"] <= 100 and res["hand"]["num_frames"] == 24
