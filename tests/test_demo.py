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
    # stage 2 ran: the visual hull from the GT poses is close to the scan, the one from estimated poses is scored
    assert 60 < res["recon"]["vh_gt"]["fscore_5mm"] <= 100
    assert 0 <= res["recon"]["vh_hybrid"]["fscore_5mm"] <= res["recon"]["vh_gt"]["fscore_5mm"] + 5
    assert 0 <= res["hand"]["detection_rate"] <= 100 and res["hand"]["num_frames"] == 24
