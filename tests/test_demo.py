import json

from showme.demo import run_demo


def test_demo_runs_and_reports(tmp_path):
    res = run_demo(tmp_path / "out", frames=6)
    saved = json.loads((tmp_path / "out" / "demo_results.json").read_text())
    assert set(saved["sequences"]) == set(res["sequences"]) and len(res["sequences"]) == 2
    for r in res["sequences"].values():
        # the simulated SfM estimate: right scale recovered, errors of the size of the injected noise
        assert abs(r["poses"]["alignment"]["scale"] - 1 / 3.7) < 0.01
        assert r["poses"]["rot_err_deg"] < 4 and r["poses"]["trans_err_m"] < 0.02
        assert 80 < r["recon"]["fscore_5mm"] <= 100
        assert r["recon_icp_from_displaced"]["fscore_5mm"] > 80
    assert (tmp_path / "out" / "data" / "20220705180000" / "masks").is_dir()
