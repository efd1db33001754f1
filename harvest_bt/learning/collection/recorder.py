"""DemoRecorder: one dataset frame per executed policy action of a run (docs/design.md §8).

Attached to a run's drivers, it wraps ``drivers.motion.execute_action`` — which only ExecuteChunk
calls: retract, back-off, bin and home moves go through ``start_move``/``step`` and are not recorded —
and, just before each action is applied, takes the observation the policy would be given at that
control step:

- the wrist RGB of the current state, downscaled to the policy's resolution
  (:func:`~harvest_bt.policy.features.downscale`); on the sim it is the renderer's colour pass alone
  at full resolution (``SimRenderer.colour()``: about 9 ms at 640×480, plus 2 ms for the downscale),
  without the depth and segmentation passes (45 ms for all three) and without touching the camera's
  noise generator or its last frame, so recording does not change the run;
- x_t = [p, r, g] from ``motion.ee_pose()`` (measured joints) and ``gripper.opening()``, as QueryPolicy forms it;
- e_t by eq. (9) from the blackboard's held target (``/target/P_hat``, ``/target/valid``,
  ``/target/confidence``: what tracking last produced), as QueryPolicy forms it;

- with ``masks=True``, the fruit-mask image of the same view (:func:`~harvest_bt.policy.features.mask_image`):
  on the sim the renderer's segmentation pass alone (``SimRenderer.fruit_segmentation()``, ~5 ms),
  every fruit still on its magnet with at least the detector's ``min_pixels`` visible — the masks the
  sim detector reports, without its random misses (a detector miss would have to draw from the
  detector's generator and change the run);

then records the action as sent (float32). An action the motion driver rejects or cannot reach is
not recorded (the attempt fails then, and its demonstration is dropped anyway).

Why the sources are the sim renderer's and not a driver interface's: the recorder needs the view at
every executed action (12 Hz), while the tree captures a frame and detects only when it queries the
policy (every k = 50 actions), and ``Camera.capture()``/``Detector.detect()`` would draw from the
camera's and the detector's noise generators (and lost frames), so calling them would change the run
being recorded. Off the sim, the default RGB source is the last frame on the blackboard (stale
between queries) and a mask source must be given.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import py_trees

from harvest_bt import blackboard as bbk
from harvest_bt.method.state import ee_state, harvest_point_state

from harvest_bt.policy.features import (ACTION_KEY, DEFAULT_IMAGE_SHAPE, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY,
                                        downscale, mask_image)

from .schema import TASK


@dataclass
class DemoFrame:
    """One recorded control step: the observation before the action, and the action."""

    image: np.ndarray      # uint8 H×W×3 at the policy's resolution
    state: np.ndarray      # x_t, float32 (7,)
    env: np.ndarray        # e_t, float32 (8,)
    action: np.ndarray     # float32 (7,)
    stamp: float           # run clock (s) at the observation
    query: bool            # the first action of a freshly queried chunk
    masks: np.ndarray | None = None  # uint8 H×W×3 fruit-mask image at the policy's resolution

    def to_lerobot(self, task: str = TASK) -> dict[str, Any]:
        """As a ``LeRobotDataset.add_frame`` dict (with its mandatory ``task``)."""
        frame = {IMAGE_KEY: self.image, STATE_KEY: self.state, ENV_KEY: self.env, ACTION_KEY: self.action,
                 "task": task}
        if self.masks is not None:
            frame[MASK_KEY] = self.masks
        return frame


def sim_mask_source(renderer: Any, min_pixels: int = 1) -> Callable[[], np.ndarray]:
    """The fruit-mask image (full resolution, :func:`~harvest_bt.policy.features.mask_image`) of the
    sim's current view: the segmentation pass alone, the fruits still on their magnet with ≥
    ``min_pixels`` visible."""
    world = renderer.world

    def masks() -> np.ndarray:
        seg = renderer.fruit_segmentation()
        ids = [int(i) for i in np.unique(seg) if i >= 0 and world.is_attached(int(i))]
        return mask_image([m for m in (seg == i for i in ids) if np.count_nonzero(m) >= min_pixels], seg.shape)

    return masks


class _BlackboardFrameSource:
    """Fallback for non-sim drivers: the last captured frame (stale between policy queries)."""

    def __init__(self, client: Callable[[], py_trees.blackboard.Client]) -> None:
        self.client = client

    def __call__(self) -> np.ndarray:
        bb = self.client()
        if not bb.exists(bbk.FRAME) or bb.get(bbk.FRAME) is None:
            raise RuntimeError("no frame on the blackboard to record")
        return np.asarray(bb.get(bbk.FRAME).rgb)


class DemoRecorder:
    """Records one :class:`DemoFrame` per action ``drivers.motion.execute_action`` executes.

    ``image_shape`` (H, W) is the policy's resolution; ``rgb_source`` a callable giving the current
    full-resolution wrist RGB (default: the sim renderer's colour pass, ``renderer.colour``, when
    ``drivers.extras`` has a ``renderer``, else the last frame on the blackboard). Use :meth:`attach`/:meth:`detach` or
    ``with DemoRecorder(drivers) as rec: run_tree(...)``; ``frames`` holds the recording, ``clear()``
    starts over. ``record_time_s`` is the wall time spent recording (render, downscale, states).
    ``masks`` records the fruit-mask image too, from ``mask_source`` (a callable giving the full-size
    H×W×3 mask image; default: :func:`sim_mask_source` of the sim renderer, else an error).
    """

    def __init__(self, drivers: Any, image_shape: tuple[int, int] = DEFAULT_IMAGE_SHAPE,
                 rgb_source: Callable[[], np.ndarray] | None = None, masks: bool = False,
                 mask_source: Callable[[], np.ndarray] | None = None) -> None:
        self.drivers = drivers
        self.image_shape = (int(image_shape[0]), int(image_shape[1]))
        self.frames: list[DemoFrame] = []
        self.record_time_s = 0.0
        self.rejected = 0
        self._client: py_trees.blackboard.Client | None = None
        self._last_chunk: Any = None
        self._original: Callable[[np.ndarray], Any] | None = None
        renderer = getattr(drivers, "extras", {}).get("renderer")
        if rgb_source is not None:
            self.rgb_source = rgb_source
        elif renderer is not None and hasattr(renderer, "colour"):
            self.rgb_source = renderer.colour
        else:
            self.rgb_source = _BlackboardFrameSource(self._blackboard)
        self.mask_source: Callable[[], np.ndarray] | None = None
        if masks:
            if mask_source is not None:
                self.mask_source = mask_source
            elif renderer is not None and hasattr(renderer, "fruit_segmentation"):
                detector = getattr(drivers, "detector", None)
                self.mask_source = sim_mask_source(renderer, int(getattr(detector, "min_pixels", 1)))
            else:
                raise ValueError("DemoRecorder(masks=True) needs a mask_source on drivers without a sim renderer")

    # -- attaching ---------------------------------------------------------------------------------------

    def attach(self) -> DemoRecorder:
        """Wrap the motion driver's ``execute_action`` (on the instance; :meth:`detach` restores it)."""
        if self._original is not None:
            return self
        motion = self.drivers.motion
        self._original = motion.execute_action
        recorder = self

        def execute_action(action: np.ndarray):
            return recorder._execute(action)

        motion.execute_action = execute_action
        return self

    def detach(self) -> None:
        if self._original is None:
            return
        motion = self.drivers.motion
        if "execute_action" in vars(motion):
            del motion.execute_action
        else:  # pragma: no cover - a motion object with __slots__ or a custom __setattr__
            motion.execute_action = self._original
        self._original = None

    def __enter__(self) -> DemoRecorder:
        return self.attach()

    def __exit__(self, *exc: Any) -> None:
        self.detach()

    def clear(self) -> None:
        self.frames = []
        self.record_time_s = 0.0
        self.rejected = 0
        self._last_chunk = None

    # -- recording ---------------------------------------------------------------------------------------

    def _blackboard(self) -> py_trees.blackboard.Client:
        # Created on first use: run_tree clears py_trees' process-wide blackboard before it ticks.
        if self._client is None:
            client = py_trees.blackboard.Client(name="harvest-bt-demo-recorder")
            for key in (bbk.P_HAT, bbk.VALID, bbk.CONFIDENCE, bbk.CHUNK, bbk.FRAME):
                client.register_key(key=key, access=py_trees.common.Access.READ)
            self._client = client
        return self._client

    def observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """(image, x_t, e_t, query) of the current control step, as the policy would be given them."""
        bb = self._blackboard()
        if not bb.exists(bbk.P_HAT) or bb.get(bbk.P_HAT) is None:
            raise RuntimeError("DemoRecorder: an action was executed with no target on the blackboard")
        motion, gripper = self.drivers.motion, self.drivers.gripper
        T = motion.ee_pose()
        x_t = ee_state(T[:3, 3], T[:3, :3], gripper.opening())
        valid = bool(bb.get(bbk.VALID)) if bb.exists(bbk.VALID) else False
        confidence = float(bb.get(bbk.CONFIDENCE)) if bb.exists(bbk.CONFIDENCE) else 0.0
        e_t = harvest_point_state(np.asarray(bb.get(bbk.P_HAT), float), T[:3, 3], valid, confidence)
        chunk = bb.get(bbk.CHUNK) if bb.exists(bbk.CHUNK) else None
        query = chunk is not self._last_chunk
        self._last_chunk = chunk
        image = downscale(self.rgb_source(), self.image_shape)
        return image, x_t, e_t, query

    def _execute(self, action: np.ndarray):
        t0 = time.perf_counter()
        image, x_t, e_t, query = self.observe()
        masks = downscale(self.mask_source(), self.image_shape) if self.mask_source is not None else None
        stamp = float(self.drivers.clock.now())
        self.record_time_s += time.perf_counter() - t0
        result = self._original(action)
        if getattr(result, "failed", False):
            self.rejected += 1
            return result
        self.frames.append(DemoFrame(image=image, state=x_t, env=e_t,
                                     action=np.asarray(action, dtype=np.float32).reshape(7).copy(),
                                     stamp=stamp, query=query, masks=masks))
        return result
