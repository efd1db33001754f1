"""The method's parameter defaults have one owner (harvest_bt.method.params): trees/params.yaml and the
perception leaf agree with it."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import yaml

import harvest_bt.trees
from harvest_bt.method.params import EXECUTION, PERCEPTION, PERSISTENCE, SCHEDULING

#: params.yaml's name for an owner's field where the two differ (W is eq. 5's window)
YAML_NAMES = {"W": "window"}


def _owned() -> dict[str, object]:
    return {f.name: getattr(owner, f.name) for owner in (PERCEPTION, SCHEDULING, PERSISTENCE, EXECUTION) for f in fields(owner)}


def test_every_method_parameter_in_params_yaml_equals_its_python_owner():
    params = yaml.safe_load((Path(harvest_bt.trees.__file__).parent / "params.yaml").read_text())["params"]
    owned = _owned()
    seen = set()
    for key, value in params.items():
        name = YAML_NAMES.get(key, key)
        if name in owned:
            assert value == owned[name] and type(value) is type(owned[name]), (key, value, owned[name])
            seen.add(name)
    assert seen == set(owned), f"params.yaml does not set {sorted(set(owned) - seen)}"


def test_the_candidate_leaf_takes_its_defaults_from_the_owner():
    from harvest_bt.behaviours.perception import BuildCandidates

    defaults = {name: info.default_value for name, info in BuildCandidates.PARAMS.items()}
    assert defaults == {f.name: getattr(PERCEPTION, f.name) for f in fields(PERCEPTION)}


def test_the_scheduling_and_tracking_leaves_take_their_defaults_from_the_owners():
    from harvest_bt.behaviours.scheduling import Schedule
    from harvest_bt.behaviours.tracking import TrackTarget

    for leaf, owner in ((Schedule, SCHEDULING), (TrackTarget, PERSISTENCE)):
        defaults = {name: info.default_value for name, info in leaf.PARAMS.items()}
        owned = {f.name: getattr(owner, f.name) for f in fields(owner)}
        assert {k: defaults[k] for k in owned} == owned, leaf.__name__
