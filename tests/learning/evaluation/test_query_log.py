"""Policy queries beside the demonstrator's chunk (harvest_bt.learning.evaluation.query_log):
hand-computed records and gains, and `eval --queries` on a policy with a known flaw (it comes in 1 cm off the line)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harvest_bt.learning.evaluation.query_log import (ComparedPolicy, approach_frame, lateral_gain, query_record,
                                                      turn_taken)
from harvest_bt.method.approach import grasp_orientation
from harvest_bt.method.state import harvest_point_state
from harvest_bt.method.transforms import matrix_to_rotvec, rotvec_to_matrix


def test_the_approach_frame_is_axis_side_up():
    assert np.allclose(approach_frame(np.array([0.6, 0.0, 0.5])), np.eye(3)[[0, 1, 2]])
    F = approach_frame(np.array([0.0, 0.7, 0.4]))  # axis +y: side = z × y = −x
    assert np.allclose(F, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]])


def test_a_query_record_in_the_approach_frame():
    P, p = np.array([0.6, 0.0, 0.5]), np.array([0.5, 0.01, 0.52])
    e_t = harvest_point_state(P, p, True, 0.9)
    chunk = np.tile([0.002, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], (100, 1))
    reference = np.tile([0.002, -0.0002, 0.0, 0.0, 0.0, 0.01, 1.0], (100, 1))
    reference[10:, 6] = 0.0  # closes from step 10
    # the hand turned 0.5 rad about z away from the grasp orientation at P̂ (approach axis x)
    R_hand = rotvec_to_matrix(np.array([0.0, 0.0, -0.5])) @ grasp_orientation(np.eye(3)[0])
    x_t = np.concatenate([p, matrix_to_rotvec(R_hand), [1.0]])
    r = query_record(e_t, x_t, chunk, reference, executed=50)
    assert r["offset"] == pytest.approx([0.1, -0.01, -0.02], abs=1e-6)
    assert r["policy"] == pytest.approx([0.1, 0.0, 0.0], abs=1e-9) and r["policy_close"] is None
    assert r["reference"] == pytest.approx([0.1, -0.01, 0.0], abs=1e-9) and r["reference_close"] == 10
    assert r["rotation_deg"] == pytest.approx(np.degrees(0.5), abs=0.01)  # 50 × 0.01 rad about z
    assert r["turn_left_deg"] == pytest.approx(np.degrees(0.5), abs=0.01)
    assert r["policy_turn_left_deg"] == pytest.approx(np.degrees(0.5), abs=0.01)  # did not turn
    assert r["reference_turn_left_deg"] == pytest.approx(0.0, abs=0.01)  # turned the whole way


def test_the_lateral_gain_is_the_slope_over_queries_near_the_fruit():
    def rec(along, side, moved, ref):
        return {"offset": [along, side, 0.0], "policy": [0.0, moved, 0.0], "reference": [0.0, ref, 0.0]}

    near = [rec(0.05, s, 0.5 * s, s) for s in (-0.01, 0.0, 0.01, 0.02)]
    far = [rec(0.3, 0.1, 0.0, 0.1), rec(-0.01, 0.01, 0.0, 0.01)]  # from home; past the harvest point
    gain = lateral_gain(near + far)
    assert gain == {"queries": 4, "policy": 0.5, "reference": 1.0, "near_m": [0.0, 0.08]}
    assert lateral_gain(near[:2] + far) is None  # too few
    assert lateral_gain([rec(0.05, 0.01, 0.0, 0.01)] * 3) is None  # no spread


def test_the_turn_taken_is_the_mean_share_of_the_turn_left():
    def rec(left, policy_left, reference_left):
        return {"turn_left_deg": left, "policy_turn_left_deg": policy_left, "reference_turn_left_deg": reference_left}

    rows = [rec(20.0, 20.0, 0.0), rec(10.0, 5.0, 0.0), rec(10.0, 12.0, 1.0), rec(2.0, 0.0, 0.0)]  # the last: < 5°
    taken = turn_taken(rows)
    assert taken["queries"] == 3 and taken["min_turn_deg"] == 5.0
    assert taken["policy"] == pytest.approx((0.0 + 0.5 - 0.2) / 3, abs=1e-3)  # none, half, 2° away
    assert taken["reference"] == pytest.approx((1.0 + 1.0 + 0.9) / 3, abs=1e-3)
    assert turn_taken([rec(2.0, 2.0, 0.0)]) is None and turn_taken([{"offset": [0, 0, 0]}]) is None


class Fixed:
    def __init__(self, chunk, uses_masks=False):
        self.chunk, self.uses_masks, self.resets, self.masks = chunk, uses_masks, 0, None

    def reset(self):
        self.resets += 1

    def predict(self, rgb, x_t, e_t, masks=None):
        self.masks = masks
        return self.chunk


def test_compared_policy_returns_the_policys_chunk_and_skips_bad_ones():
    good = np.zeros((100, 7))
    e_t = harvest_point_state(np.array([0.6, 0.0, 0.5]), np.array([0.5, 0.0, 0.5]), True, 0.9)
    policy, reference = Fixed(good, uses_masks=True), Fixed(good)
    compared = ComparedPolicy(policy, reference, executed=50)
    assert compared.predict(None, np.zeros(7), e_t, masks="M") is good and policy.masks == "M"
    policy.chunk = np.full((100, 7), np.nan)
    assert np.isnan(compared.predict(None, np.zeros(7), e_t, masks="M")).all()  # for QueryPolicy to refuse
    assert len(compared.take()) == 1 and compared.take() == []
    compared.reset()
    assert policy.resets == reference.resets == 1 and compared.uses_masks
    with pytest.raises(ValueError, match="executed"):
        ComparedPolicy(policy, reference, executed=0)


def test_eval_queries_show_a_policy_that_ignores_the_offset(tmp_path):
    """A 'checkpoint' that is the demonstrator aiming 1.5 cm sideways: it comes in parallel to the
    line (gain ≈ 0) where the demonstrator converges on it (≈ 1)."""
    from harvest_bt import session as session_module  # where the evaluation makes its policies
    from conftest import sim_profile
    from harvest_bt.learning.collection.handover import OffsetDemonstrator
    from harvest_bt.learning.evaluation import evaluate as ev

    real = session_module.make_policy

    def make_policy(config, control_rate, seed, demonstrator=None):
        if config.get("checkpoint") == "offset-policy":
            return OffsetDemonstrator(real({"type": "demonstrator"}, control_rate, seed, demonstrator), 0.015, 0.0)
        return real(config, control_rate, seed, demonstrator)

    mp = pytest.MonkeyPatch()
    mp.setattr(session_module, "make_policy", make_policy)
    try:
        ev.evaluate({"offset": "offset-policy", "demo": None}, tmp_path, cases=2, seed=0, progress=False, queries=True,
                    profile=sim_profile())
    finally:
        mp.undo()
    rows = [json.loads(line) for line in (tmp_path / "offset" / "queries.jsonl").read_text().splitlines()]
    attempts = [json.loads(line) for line in (tmp_path / "offset" / "attempts.jsonl").read_text().splitlines()]
    assert rows and {r["attempt"] for r in rows} == {a["attempt"] for a in attempts}
    assert all(r["layout"] == "sparse" and r["query"] >= 0 for r in rows)
    near = [r for r in rows if 0 < r["offset"][0] < 0.08]
    assert near and all(abs(r["offset"][1] + 0.015) < 0.006 for r in near)  # the hand 1.5 cm to the side
    assert all(abs(r["policy"][1]) < 0.005 and abs(r["reference"][1]) > 0.01 for r in near)
    state = json.loads((tmp_path / "eval.json").read_text())
    assert set(state["lateral_gain"]) == {"offset"} and not (tmp_path / "demo" / "queries.jsonl").exists()
    taken = state["turn_taken"]["offset"]  # both turn the hand from home onto (about) the grasp orientation
    assert taken["queries"] >= 1 and taken["policy"] > 0.8 and taken["reference"] > 0.9
