"""A hand–eye calibration given as numbers: T_XC, the camera's optical frame C in a frame X of the arm.

The URDF may carry the camera as a frame (the shipped harvest arm does: ``camera_optical``), but an arm
bought without one, or a camera re-mounted and calibrated, gives the transform as the output of a
hand–eye calibration (OpenCV's ``calibrateHandEye``, MoveIt's or easy_handeye's). ``arm.yaml`` takes
it under ``hand_eye`` (docs/design.md §3), inline or as the name of a file beside ``arm.yaml``::

    hand_eye:
      parent: tool0                 # the arm frame X the calibration is relative to (default: the TCP frame)
      translation: [0.0, -0.05, 0.04]   # m, C's origin in X
      quaternion: [0.0, 0.0, 0.0, 1.0]  # x, y, z, w (scipy's order); or rpy: [r, p, y] (rad, fixed
                                        # axes x-y-z), or rotation: a 3×3 matrix (rows)

or easy_handeye's saved calibration as it is (``transformation: {x, y, z, qx, qy, qz, qw}`` with
``robot_effector_frame`` as the parent). C must be the *optical* frame (OpenCV: x right, y down,
z forward), the frame eq. (6) back-projects in; a ``camera_link``-style frame (x forward) is not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

ROTATION_KEYS = ("quaternion", "rpy", "rotation")


@dataclass(frozen=True)
class HandEye:
    """T_XC (4×4) and the name of X (None: the TCP frame). ``source`` says where it was read."""

    parent: str | None
    T: np.ndarray
    source: str


def _numbers(value: Any, n: int, what: str) -> np.ndarray:
    if (not isinstance(value, (list, tuple)) or len(value) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ValueError(f"{what} must be a list of {n} numbers (got {value!r})")
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{what} must hold finite numbers (got {value!r})")
    return array


def _rotation(entry: dict, where: str) -> np.ndarray:
    given = [key for key in ROTATION_KEYS if key in entry]
    if len(given) != 1:
        raise ValueError(f"{where}: give exactly one of {', '.join(ROTATION_KEYS)} (got {given or 'none'})")
    key = given[0]
    if key == "quaternion":
        q = _numbers(entry[key], 4, f"{where}: quaternion")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise ValueError(f"{where}: quaternion [x, y, z, w] must have unit norm (norm {norm:.6g})")
        return Rotation.from_quat(q / norm).as_matrix()
    if key == "rpy":
        return Rotation.from_euler("xyz", _numbers(entry[key], 3, f"{where}: rpy")).as_matrix()
    rows = entry[key]
    if not isinstance(rows, list) or len(rows) != 3:
        raise ValueError(f"{where}: rotation must be a 3×3 matrix given as 3 rows (got {rows!r})")
    R = np.stack([_numbers(row, 3, f"{where}: rotation row") for row in rows])
    error = float(np.abs(R @ R.T - np.eye(3)).max())
    if error > 1e-4 or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: rotation is not a rotation matrix (|R Rᵀ − I| = {error:.2g}, det {np.linalg.det(R):.4g})")
    return R


def _from_easy_handeye(entry: dict, where: str) -> tuple[str | None, np.ndarray, np.ndarray]:
    t = entry["transformation"]
    keys = ("x", "y", "z", "qx", "qy", "qz", "qw")
    if not isinstance(t, dict) or set(keys) - set(t):
        raise ValueError(f"{where}: transformation must have keys {', '.join(keys)} (got {t!r})")
    numbers = _numbers([t[k] for k in keys], 7, f"{where}: transformation")
    R = _rotation({"quaternion": numbers[3:].tolist()}, where)
    if entry.get("eye_on_hand") is False:
        raise ValueError(f"{where}: an eye-on-base calibration (eye_on_hand: false) is not a wrist camera's hand–eye")
    parent = entry.get("robot_effector_frame")
    return (str(parent) if parent else None), numbers[:3], R


def parse_hand_eye(value: Any, base_dir: Path, where: str) -> HandEye:
    """The ``hand_eye`` entry of ``arm.yaml`` (a mapping, or a file name relative to ``base_dir``).

    ``where`` prefixes every error (the arm.yaml path and key): ValueError, one line.
    """
    source = where
    if isinstance(value, str):
        path = (base_dir / value).resolve()
        if not path.is_file():
            raise ValueError(f"{where}: names no file ({path} does not exist)")
        try:
            value = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from exc
        if isinstance(value, dict) and set(value) == {"hand_eye"}:
            value = value["hand_eye"]
        where = source = str(path)
    if not isinstance(value, dict):
        raise ValueError(f"{where}: must be a mapping (parent, translation and a rotation) or a file name "
                         f"(got {value!r})")
    if "transformation" in value:
        parent, translation, R = _from_easy_handeye(value, where)
    else:
        unknown = set(value) - {"parent", "translation", *ROTATION_KEYS}
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {sorted(unknown)} (allowed: parent, translation, "
                             f"{', '.join(ROTATION_KEYS)})")
        if "translation" not in value:
            raise ValueError(f"{where}: missing translation [x, y, z] (m)")
        translation = _numbers(value["translation"], 3, f"{where}: translation")
        R = _rotation(value, where)
        parent = value.get("parent")
        if parent is not None and (not isinstance(parent, str) or not parent):
            raise ValueError(f"{where}: parent must be a frame name (got {parent!r})")
    if float(np.linalg.norm(translation)) > 1.0:
        raise ValueError(f"{where}: translation {translation.tolist()} is over 1 m from the parent frame: "
                         "metres expected (a calibration in mm?)")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, translation
    return HandEye(parent=parent, T=T, source=source)


def describe(hand_eye: HandEye) -> str:
    """One line for the run log: where the hand–eye transform came from, and what it is."""
    angle = math.degrees(float(np.linalg.norm(Rotation.from_matrix(hand_eye.T[:3, :3]).as_rotvec())))
    return (f"hand-eye from {hand_eye.source}: camera at {np.round(hand_eye.T[:3, 3], 4).tolist()} m, "
            f"turned {angle:.1f}° in {hand_eye.parent or 'the TCP frame'}")
