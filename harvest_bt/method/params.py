"""The method's parameter defaults, one owner each (docs/design.md §4).

Every function of :mod:`harvest_bt.method` and every leaf that takes one of these parameters takes
its default from here; ``trees/params.yaml`` (the user's file) sets the values the shipped trees
run with, and tests/method/test_method_params.py checks it agrees with these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PerceptionParams:
    """Eq. (4)–(7): confidence floor c_min; eq. (5)'s depth threshold τ_z (m), search window W (px),
    EDT weight λ_d (per px) and depth weight λ_z (per m); eq. (7)'s occluder depth margin δ (m) and
    boundary dilation r (px)."""

    c_min: float = 0.5
    tau_z: float = 0.015
    window: int = 21
    lambda_d: float = 1.0
    lambda_z: float = 200.0
    delta: float = 0.01
    r: int = 3


@dataclass(frozen=True)
class SchedulingParams:
    """Eq. (8): occlusion weight w_o, travel weight w_d, pre-grasp standoff (m) and the workspace
    diameter (m) that normalises the travel d̂."""

    w_o: float = 1.0
    w_d: float = 0.5
    standoff: float = 0.10
    workspace_diameter: float = 1.6


@dataclass(frozen=True)
class PersistenceParams:
    """Eq. (10) and §III-F: association thresholds τ_iou and τ_p (m), blend factor α, confidence
    decay γ, misses before abort T_max (cycles)."""

    tau_iou: float = 0.3
    tau_p: float = 0.03
    alpha: float = 0.5
    gamma: float = 0.8
    T_max: int = 5


@dataclass(frozen=True)
class ExecutionParams:
    """Policy execution (paper): the control and observation rate f (Hz; one action per period, the
    drivers and the policy run at it) and the actions k executed per policy query."""

    control_rate: float = 12.0
    k: int = 50


PERCEPTION = PerceptionParams()
SCHEDULING = SchedulingParams()
PERSISTENCE = PersistenceParams()
EXECUTION = ExecutionParams()
