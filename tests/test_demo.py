import json

from showme.demo import run_demo


def test_demo_runs_and_reports(tmp_path):
    res = run_demo(tmp_path / "out", frames=24)
    saved = json.loads((tmp_path / "out" / "demo_results.json").read_text())
    assert saved["sequence"] == res["sequence"]
    assert (tmp_path / "out" / "contact_sheet.png").is_file()
    assert (tmp_path / "out" / "estimates" / res["sequence"] / "joints_mediapipe-pnp.json").is_file()
    # the simulated SfM estimate: right scale recovered, errors of the size of the injected noise
    assert abs(res["poses"]["alignment"]["scale"] - 1 / 3.7) < 0.01
    assert res["poses"]["rot_err_deg"] < 4 and res["poses"]["trans_err_m"] < 0.02
    assert 80 < res["recon"]["fscore_5mm"] <= 100 and res["recon_icp_from_displaced"]["fscore_5mm"] > 80
    assert 0 <= res["hand"]["detection_rate"] <= 100 and res["hand"]["num_frames"] == 24
