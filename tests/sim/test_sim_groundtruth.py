"""The annotated harvest point of the sim's ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harvest_bt.drivers.sim.groundtruth import HARVEST_POINT_ELEVATION, annotated_harvest_point


def test_harvest_point_rule():
    c = np.array([0.7, 0.2, 0.5])
    r = 0.04
    hp = annotated_harvest_point(c, r, c + [0.0, 0.0, 0.07])
    assert np.linalg.norm(hp - c) == pytest.approx(r)
    assert hp[2] == pytest.approx(c[2] - r * math.sin(HARVEST_POINT_ELEVATION))
    horiz = (hp - c)[:2] / np.linalg.norm((hp - c)[:2])
    assert np.allclose(horiz, -c[:2] / np.linalg.norm(c[:2]))  # faces the base axis
