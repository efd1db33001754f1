"""Eq. (8): pre-grasp convention, normalised travel, priority and ranking, with numbers by hand."""

import numpy as np
import pytest

from harvest_bt.method.approach import grasp_orientation
from harvest_bt.method.scheduling import (approach_poses, normalised_travel, pregrasp_position, priority,
                                        rank_candidates, split_by_reach)
from harvest_bt.types import Candidate, Detection


def cand(P_B, phi, name):
    det = Detection(mask=np.zeros((2, 2), bool), u=np.zeros(2), confidence=0.9, source_id=name)
    return Candidate(
        detection=det, u_star=np.zeros(2, int), z_med=1.0, P_C=np.zeros(3), P_B=np.array(P_B), phi=phi
    )


def test_pregrasp_is_radial_standoff():
    np.testing.assert_allclose(pregrasp_position([0.6, 0.8, 0.3]), [0.54, 0.72, 0.3])
    np.testing.assert_allclose(pregrasp_position([0.6, 0.8, 0.3], standoff=0.2), [0.48, 0.64, 0.3])
    np.testing.assert_allclose(pregrasp_position([0.0, 0.0, 0.5]), [-0.1, 0.0, 0.5])  # on the axis


def test_approach_poses_are_the_pregrasp_and_the_grasp_in_the_approach_orientation():
    pre, grasp = approach_poses([0.6, 0.8, 0.3], standoff=0.1)
    np.testing.assert_allclose(pre[:3, 3], [0.54, 0.72, 0.3])
    np.testing.assert_allclose(grasp[:3, 3], [0.6, 0.8, 0.3])
    R = grasp_orientation(np.array([0.6, 0.8, 0.0]))
    np.testing.assert_allclose(pre[:3, :3], R)
    np.testing.assert_allclose(grasp[:3, :3], R)
    np.testing.assert_allclose(grasp[:3, 2], [0.6, 0.8, 0.0], atol=1e-12)  # tool z along the approach
    np.testing.assert_allclose(pre[3], [0, 0, 0, 1])


def test_split_by_reach_needs_both_poses_and_keeps_the_order():
    within_0_9 = lambda T: np.linalg.norm(T[:3, 3]) <= 0.9  # noqa: E731 (a reach sphere)
    a = cand([0.5, 0.0, 0.3], 0.5, "a")     # both poses inside
    b = cand([0.95, 0.0, 0.0], 0.1, "b")    # pre-grasp at 0.85 m inside, grasp at 0.95 m outside
    c = cand([0.0, 0.6, 0.3], 0.2, "c")
    d = cand([1.5, 0.2, 0.1], 0.0, "d")     # both outside
    kept, out = split_by_reach([a, b, c, d], within_0_9, standoff=0.1)
    assert [x.source_id for x in kept] == ["a", "c"] and [x.source_id for x in out] == ["b", "d"]
    assert split_by_reach([], within_0_9) == ([], [])


def test_normalised_travel():
    # Pre-grasp (0.54, 0.72, 0.3); the gripper 0.4 m above it; 0.4 / 1.6 = 0.25.
    assert normalised_travel([0.54, 0.72, 0.7], [0.6, 0.8, 0.3]) == pytest.approx(0.25)
    assert normalised_travel([0.54, 0.72, 0.7], [0.6, 0.8, 0.3], workspace_diameter=0.8) == pytest.approx(0.5)


def test_priority_numbers():
    assert priority(0.2, 0.25) == pytest.approx(0.8 - 0.125)
    assert priority(0.2, 0.25, w_o=2.0, w_d=1.0) == pytest.approx(1.6 - 0.25)


def test_rank_fills_priority_and_sorts_descending_stably():
    p_ee = np.array([0.4, 0.0, 0.3])
    a = cand([0.5, 0.0, 0.3], 0.5, "a")  # d̂ = 0:               J = 0.5
    b = cand([1.3, 0.0, 0.3], 0.1, "b")  # pre-grasp 0.8 m away: J = 0.9 - 0.25 = 0.65
    d = cand([0.5, 0.0, 1.9], 0.0, "d")  # pre-grasp 1.6 m away: J = 1.0 - 0.5 = 0.5 (ties a)
    c = cand([1.3, 0.0, 0.3], 0.1, "c")  # same as b
    ranked = rank_candidates([a, b, d, c], p_ee)
    assert [x.source_id for x in ranked] == ["b", "c", "a", "d"]
    assert [x.priority for x in (a, b, c, d)] == pytest.approx([0.5, 0.65, 0.65, 0.5])


def test_rank_empty():
    assert rank_candidates([], np.zeros(3)) == []
