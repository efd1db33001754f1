"""Profiles are checked against their backend's schema before anything starts: misspelt keys with a
did-you-mean, values of the wrong type or out of range, and profile params no tree has."""

from __future__ import annotations

import pytest
import yaml

from harvest_bt.cli import main
from harvest_bt.config_schema import Section, Variants, check_config, value
from harvest_bt.drivers.profiles import ProfileError, load_profile
from harvest_bt.session import Session

SPEC = Section({
    "rate": value(float, 0.0, 1.0),
    "camera": Section({"width": value(int, 32)}),
    "detector": Variants({"a": Section({"x": value(int)}), "b": Section({"y": value(str)})}, default="a"),
    "extra": Section(open=True),
})


@pytest.mark.parametrize("config, problems", [
    ({"rate": 0.5, "camera": {"width": 64}, "detector": {"type": "b", "y": "z"}, "extra": {"anything": 1}}, []),
    ({"rat": 0.5}, ["config: unknown key 'rat' (did you mean 'rate'?)"]),
    ({"zzz": 1}, ["config: unknown key 'zzz' (known: rate, camera, detector, extra)"]),
    ({"rate": 1.5}, ["config.rate = 1.5 is above the maximum 1.0"]),
    ({"rate": float("nan")}, ["config.rate = nan is not a finite number"]),
    ({"rate": "fast"}, ["config.rate expects float, got str 'fast'"]),
    ({"camera": {"width": 8}}, ["config.camera.width = 8 is below the minimum 32"]),
    ({"camera": [64]}, ["config.camera must be a mapping, got list [64]"]),
    ({"detector": {"x": 1}}, []),                                   # the default variant
    ({"detector": {"type": "b", "x": 1}}, ["config.detector: unknown key 'x' (known: type, y)"]),
    ({"detector": {"type": "c"}}, ["config.detector.type = 'c' is not one of 'a', 'b'"]),
    ({"camera": None, "detector": None}, []),                       # null: the defaults
])
def test_check_config(config, problems):
    assert check_config(config, SPEC) == problems


def test_the_shipped_profiles_fit_their_schemas():
    for name in ("sim", "mock", "d405"):
        load_profile(name).check()


@pytest.mark.parametrize("config, says", [
    ({"lost_frame_rat": 0.1}, "config: unknown key 'lost_frame_rat' (did you mean 'lost_frame_rate'?)"),
    ({"lost_frame_rate": -0.5}, "config.lost_frame_rate = -0.5 is below the minimum 0.0"),
    ({"detector": {"type": "ground_truth", "dropout": 1.5}}, "config.detector.dropout = 1.5 is above the maximum 1.0"),
    ({"detector": {"type": "ground_truth", "confidnce": 0.9}}, "unknown key 'confidnce' (did you mean 'confidence'?)"),
    ({"camera": {"widht": 640}}, "config.camera: unknown key 'widht' (did you mean 'width'?)"),
    ({"layout": "moderat"}, "config.layout = 'moderat' is not one of"),
    ({"policy": {"type": "act", "checkpint": "x"}}, "config.policy: unknown key 'checkpint'"),
    ({"demonstrator": {"part_at": -0.04}}, "config.demonstrator.part_at = -0.04 is below the minimum 0.0"),
    ({"demonstrator": {"part_opening": 1.5}}, "config.demonstrator.part_opening = 1.5 is above the maximum 1.0"),
])
def test_a_bad_sim_profile_is_refused_before_any_driver(config, says):
    profile = load_profile("sim").with_config(config)
    with pytest.raises(ProfileError, match=None) as raised:
        Session.create("harvest", profile)
    assert says in str(raised.value) and "\n" not in str(raised.value)


def test_profile_params_must_be_some_trees_parameter(tmp_path, capsys):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump({"description": "x", "backend": "harvest_bt.drivers.mock.profile:build",
                                    "params": {"kk": 10}, "config": {"confidnce": 0.9}}))
    assert main(["run", "harvest", "--profile", str(path), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.strip() == (f"harvest-bt: error: {path}: config: unknown key 'confidnce' "
                                               "(did you mean 'confidence'?)")
    path.write_text(yaml.safe_dump({"description": "x", "backend": "harvest_bt.drivers.mock.profile:build",
                                    "params": {"kk": 10}, "config": {}}))
    assert main(["run", "harvest", "--profile", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "params: 'kk' is no tree's parameter (did you mean 'k'?)" in capsys.readouterr().err
