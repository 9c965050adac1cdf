"""Typed settings, presets and the method listing: checked once, one-line errors, round trips."""

from __future__ import annotations

import dataclasses
import json
import sys
import types

import pytest
from typer.testing import CliRunner

from showme.cli import _parse_method_settings, app
from showme.errors import ShowmeError
from showme.poses.base import REGISTRY as POSES
from showme.poses.base import get_method as pose_method
from showme.recon.base import REGISTRY as RECON
from showme.recon.base import get_method as recon_method

runner = CliRunner()


def all_methods():
    return [(reg, name) for reg in (POSES, RECON) for name in reg.names()]


@pytest.mark.parametrize("reg,name", all_methods(), ids=lambda v: v if isinstance(v, str) else v.kind)
def test_every_method_has_typed_documented_settings_that_round_trip(reg, name):
    cls = reg.methods[name]
    s = cls.Settings()
    assert cls.Settings.from_dict(s.to_dict()) == s
    assert json.loads(json.dumps(s.to_dict())) == s.to_dict()  # saved beside results as JSON
    assert cls.summary, f"{name} has no summary for `showme methods`"
    for field in cls.Settings.describe():
        assert field["doc"], f"{name}.{field['name']} has no help"
    for preset in cls.presets:  # every preset is valid settings of its method
        m = reg.get(f"{name}-{preset}")
        assert m.preset == preset and m.label == f"{name}-{preset}"
        for key in cls.presets[preset]:
            if "." not in key:
                assert getattr(m.conf, key) == cls.presets[preset][key]


def test_a_wrong_value_is_one_line_naming_the_key_and_the_choices():
    with pytest.raises(ShowmeError) as e:
        pose_method("hybrid", {"depth": "maybe"})
    line = e.value.one_line()
    assert "\n" not in line
    assert "hybrid: setting 'depth' must be one of auto, on, off, not 'maybe'" in line
    with pytest.raises(ShowmeError, match="vh: setting 'resolution' must be an integer, not 'big'"):
        recon_method("vh", {"resolution": "big"})
    with pytest.raises(ShowmeError, match="setting 'refine_poses' must be true or false, not 1"):
        recon_method("sdf", {"refine_poses": 1})  # 1 is not a bool
    with pytest.raises(ShowmeError, match="sfm: unknown setting 'peak'.*peak_threshold"):
        pose_method("sfm", {"peak": 0.1})
    # the nested settings are checked too, when the method is made
    with pytest.raises(ShowmeError, match="hybrid: setting 'sfm' must be a dict of sfm settings"):
        pose_method("hybrid", {"sfm": {"featurs": "xfeat"}})
    with pytest.raises(ShowmeError, match="sfm: setting 'mapper' must be one of"):
        pose_method("hybrid", {"sfm": {"mapper": "magic"}})
    with pytest.raises(ShowmeError, match="sdf: setting 'pose_pass' must be overrides.*'fine_sample' is not one"):
        recon_method("sdf", {"pose_pass": {"fine_sample": 8}})
    with pytest.raises(ShowmeError, match="setting 'stages' must be overrides.*'lr_sfd' is not one"):
        recon_method("fdr", {"stages": [[32, 10, 0.0, {"lr_sfd": 0.0}]]})
    with pytest.raises(ShowmeError, match="setting 'stages' must be a list of"):
        recon_method("fdr", {"stages": [[32, 10]]})


def test_settings_are_frozen_and_a_float_takes_an_int():
    m = recon_method("sdf", {"lr_sdf": 1})
    assert m.conf.lr_sdf == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.conf.lr_sdf = 2.0


def test_a_dotted_key_sets_one_entry_and_a_plain_key_replaces_the_whole_dict():
    default = recon_method("sdf").conf.pose_pass
    one = recon_method("sdf", {"pose_pass.fine_samples": 8}).conf.pose_pass
    assert one == {**default, "fine_samples": 8}
    assert recon_method("sdf", {"pose_pass": {"fine_samples": 8}}).conf.pose_pass == {"fine_samples": 8}
    assert pose_method("hybrid", {"sfm.features": "xfeat"}).conf.sfm == {"features": "xfeat"}
    with pytest.raises(ShowmeError, match="setting 'depth' is not a dict"):
        pose_method("hybrid", {"depth.x": 1})


def test_presets_by_name_or_apart_and_the_callers_settings_win():
    a = pose_method("hybrid-depthmasks")
    b = pose_method("hybrid", preset="depthmasks")
    assert a.conf == b.conf and a.conf.masks == "depth" and a.name == "hybrid"
    assert pose_method("hybrid-depthmasks", {"masks": "gt"}).conf.masks == "gt"
    with pytest.raises(ShowmeError, match="contradicts"):
        pose_method("hybrid-depthmasks", preset="rgb")
    with pytest.raises(ShowmeError, match="method 'hybrid' has no preset 'fast'"):
        pose_method("hybrid", preset="fast")
    with pytest.raises(ShowmeError, match="unknown pose method 'hybrid-fast'.*hybrid-depthmasks"):
        pose_method("hybrid-fast")
    # the run's sdf: one stage with the pose pass's settings, the poses refined in it (known answer)
    video = recon_method("sdf-video").conf
    assert (video.fine_samples, video.window_voxels, video.lr_sdf, video.lr_decay, video.w_eikonal,
            video.reg_points, video.init_sharpness, video.init_band_voxels, video.pose_pass_iterations) == \
        (16, 4.0, 0.05, 1.0, 0.1, "random", 2.0, 4.0, 0)
    assert pose_method("hybrid-video").conf.sfm == {"init_min_num_inliers": 50, "abs_pose_min_num_inliers": 15}


def test_method_settings_on_commands_that_run_several_methods():
    conf = _parse_method_settings(["hybrid.depth=off", "hybrid.sfm.features=xfeat", "vh.resolution=48"],
                                  ["hybrid", "vh"])
    assert conf == {"hybrid": {"depth": "off", "sfm.features": "xfeat"}, "vh": {"resolution": 48}}
    assert pose_method("hybrid", conf["hybrid"]).conf.sfm == {"features": "xfeat"}
    with pytest.raises(ShowmeError, match="for method 'sdf', which this command does not run"):
        _parse_method_settings(["sdf.rays=64"], ["hybrid", "vh"])
    with pytest.raises(ShowmeError, match="does not name its method"):
        _parse_method_settings(["rays=64"], ["sdf"])


def test_showme_methods_lists_every_method_preset_and_setting():
    r = runner.invoke(app, ["methods", "--json"])
    assert r.exit_code == 0, r.output
    listed = {m["name"]: m for m in json.loads(r.output)["methods"]}
    assert set(listed) == set(POSES.names()) | set(RECON.names())
    assert "depthmasks" in listed["hybrid"]["presets"] and "fixed" in listed["sdf"]["presets"]
    sfm = {s["name"]: s for s in listed["sfm"]["settings"]}
    assert sfm["mapper"]["default"] == "incremental" and "incremental, global, both" in sfm["mapper"]["type"]
    r = runner.invoke(app, ["methods", "sdf-fixed"])
    assert r.exit_code == 0 and "preset sdf-fixed: refine_poses=false" in r.output and "fine_samples = 40" in r.output
    r = runner.invoke(app, ["methods", "nothing"])
    assert r.exit_code == 2 and "unknown method 'nothing'" in r.output


def test_the_help_lists_the_registry(tmp_path):
    r = runner.invoke(app, ["poses", "--help"], terminal_width=200)
    assert r.exit_code == 0
    for text in ("hybrid-depthmasks", "sfm-real-dark", "verify_min_inlier_ratio=0.5", "hand-smooth"):
        assert text in r.output, text
    r = runner.invoke(app, ["reconstruct", "--help"], terminal_width=200)
    assert "sdf-fixed" in r.output and "pose_pass_iterations=500" in r.output


@pytest.fixture
def toy_module(monkeypatch):
    """A stage-1 method in a module of its own, registered as a newcomer would (README, "add a method")."""
    src = '''
from dataclasses import dataclass
from typing import ClassVar

from showme.poses.base import PoseMethod, register
from showme.settings import Settings, setting


@dataclass(frozen=True)
class ToySettings(Settings):
    owner: ClassVar[str] = "toy"
    offset_m: float = setting(0.0, "translation added to every GT pose, metres")


@register
class Toy(PoseMethod):
    name = "toy"
    summary = "the GT poses shifted by offset_m"
    Settings = ToySettings
    presets = {"far": {"offset_m": 1.0}}

    def estimate(self, seq, work_dir=None):
        pf = seq.gt_poses_file()
        for T in pf.poses.values():
            if T is not None:
                T[2, 3] += self.conf.offset_m
        pf.method = self.name
        return pf
'''
    mod = types.ModuleType("toy_method")
    monkeypatch.setitem(sys.modules, "toy_method", mod)
    POSES.names()  # the built-in methods first
    monkeypatch.setattr(POSES, "methods", dict(POSES.methods))
    monkeypatch.setattr(POSES, "variants", dict(POSES.variants))
    exec(compile(src, "toy_method.py", "exec"), mod.__dict__)
    return mod


def test_a_new_method_is_one_file_and_its_registration(toy_module, full_seq, tmp_path):
    from showme.data.poses_file import read_poses

    r = runner.invoke(app, ["methods", "toy"])
    assert r.exit_code == 0 and "preset toy-far: offset_m=1.0" in r.output and "offset_m = 0.0" in r.output
    r = runner.invoke(app, ["poses", "--help"], terminal_width=200)
    assert "toy (presets: toy-far): offset_m=0.0" in r.output
    out = tmp_path / "p.json"
    r = runner.invoke(app, ["poses", str(full_seq), "--method", "toy-far", "--out", str(out), "--set", "offset_m=0.5"])
    assert r.exit_code == 0, (r.output, r.exception)
    pf = read_poses(out)
    assert pf.settings["offset_m"] == 0.5 and pf.info["preset"] == "far"
    from showme.data.sequence import open_sequence

    gt = open_sequence(full_seq).gt_poses()
    f = next(iter(gt))
    assert abs(pf.poses[f][2, 3] - gt[f][2, 3] - 0.5) < 1e-9
