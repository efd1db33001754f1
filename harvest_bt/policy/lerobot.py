"""The LeRobot ACT policy driver (docs/design.md §6): a trained checkpoint behind the ``Policy`` protocol.

``LeRobotPolicy.from_checkpoint(path)`` loads ``ACTPolicy.from_pretrained`` and the pre/post
processors saved with it (``make_pre_post_processors(config, pretrained_path=...)``, i.e.
``PolicyProcessorPipeline.from_pretrained`` on ``policy_preprocessor.json`` /
``policy_postprocessor.json``). ``predict(rgb, x_t, e_t)`` downscales the full-resolution wrist frame
to the policy input with the same ``downscale`` the dataset side uses, normalises through the saved
preprocessor, asks the model for its whole chunk (``predict_action_chunk``: the tree executes the
first k itself, so LeRobot's ``select_action`` queue is not used), unnormalises and returns H×7
float64 actions in the project's convention (docs/design.md §3): per-step displacements, converted from
the chunk frame when the checkpoint's ``harvest_bt_policy.json`` says it predicts in that frame
(:mod:`.action_frames`).

Measured on this machine's CPU (2 shared cores), 96×128 input, the default model of
:mod:`harvest_bt.learning.training.configuration_act`: ~20–30 ms per chunk, downscaling and
processors included.

The Diffusion Policy baseline (``config.type == "diffusion"``) loads the same way through its own
policy class (``DiffusionPolicy``); its ``predict_action_chunk`` returns ``n_action_steps`` actions
from the current step on (56 for
:data:`~harvest_bt.learning.training.configuration_diffusion.DIFFUSION_DEFAULTS`: horizon 64, one
observation step), so ``chunk_size`` is 56 ≥ the k = 50 the tree executes. Its sampling starts
from Gaussian noise: the driver draws it from its own generator, seeded with ``seed`` at load and at
every ``reset()``, so a run (and each attempt) is reproducible.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .action_frames import check_action_frame, read_action_frame, steps_from_chunk
from .checkpoints import method_of, resolve_pretrained_dir
from .features import ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY, downscale

if TYPE_CHECKING:
    from lerobot.policies.pretrained import PreTrainedPolicy
    from lerobot.processor import PolicyProcessorPipeline

#: Policy types (``config.type``) this driver can run, with their LeRobot names in ``name``.
SUPPORTED_TYPES = {"act": "ACT", "diffusion": "Diffusion Policy"}

PREPROCESSOR_FILE = "policy_preprocessor.json"
POSTPROCESSOR_FILE = "policy_postprocessor.json"


def _first_line(exc: BaseException) -> str:
    """``Type: first line of the message`` (library errors can run to many lines)."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


class LeRobotPolicy:
    """A LeRobot ACT or Diffusion Policy checkpoint as a harvest-bt ``Policy``: (RGB, x_t, e_t) → H×7
    chunk (H = ``chunk_size``: ACT its chunk, diffusion its n_action_steps; "diffusion" ignores e_t).

    ``image_shape`` is the policy input (H, W) read from the checkpoint's config; ``method`` is
    "hp-act" (e_t fed as ``observation.environment_state``), "act-rgb" (e_t ignored) or "act-mask"
    (needs ``masks=`` on ``predict``).
    """

    def __init__(self, policy: PreTrainedPolicy, preprocessor: PolicyProcessorPipeline,
                 postprocessor: PolicyProcessorPipeline, checkpoint: Path, device: str = "cpu",
                 seed: int = 0, action_frame: str = "step") -> None:
        import torch

        self._torch = torch
        self.policy, self.preprocessor, self.postprocessor = policy, preprocessor, postprocessor
        self.checkpoint, self.device = Path(checkpoint), device
        config = policy.config
        self.config = config
        self.method = method_of(config)
        image = config.input_features[IMAGE_KEY].shape  # (3, H, W)
        self.image_shape = (int(image[1]), int(image[2]))
        self.policy_type = getattr(config, "type", "act")
        # the number of actions predict returns: ACT its chunk_size, diffusion its n_action_steps
        self.chunk_size = int(config.n_action_steps if self.policy_type == "diffusion" else config.chunk_size)
        self.seed = int(seed)
        self.action_frame = check_action_frame(action_frame)
        self._generator = torch.Generator(device="cpu").manual_seed(self.seed)
        self.uses_env_state = ENV_KEY in config.input_features
        self.uses_masks = MASK_KEY in config.input_features
        unknown = set(config.input_features) - {IMAGE_KEY, MASK_KEY, STATE_KEY, ENV_KEY}
        if unknown:
            raise ValueError(f"checkpoint {checkpoint} has inputs this driver cannot form: {sorted(unknown)}")
        self.name = f"{self.method} ({SUPPORTED_TYPES.get(self.policy_type, self.policy_type)}, {self.checkpoint}, {device})"

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", seed: int = 0) -> "LeRobotPolicy":
        """Load a checkpoint: a ``pretrained_model`` directory, a step directory holding one, or a
        training output directory (its ``checkpoints/last``). One-line FileNotFoundError when the
        directory, its weights or its processor files are missing."""
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies import make_pre_post_processors
        from lerobot.policies.factory import get_policy_class

        pretrained = resolve_pretrained_dir(path)
        for name in (PREPROCESSOR_FILE, POSTPROCESSOR_FILE):
            if not (pretrained / name).is_file():
                raise FileNotFoundError(f"{pretrained} has no {name}: a policy checkpoint must carry the "
                                        "processors it was trained with (normalisation statistics)")
        try:
            config = PreTrainedConfig.from_pretrained(pretrained)
        except Exception as exc:  # a truncated or hand-edited config.json: draccus/json raise many kinds
            raise ValueError(f"{pretrained / 'config.json'}: not a LeRobot policy config "
                             f"({_first_line(exc)})") from exc
        if config.type not in SUPPORTED_TYPES:
            raise ValueError(f"{pretrained} holds a {config.type!r} policy; this driver runs "
                             f"{', '.join(repr(t) for t in SUPPORTED_TYPES)} checkpoints")
        if IMAGE_KEY not in (config.input_features or {}):
            raise ValueError(f"{pretrained}: the policy has no {IMAGE_KEY} input")
        config.device = device
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # LeRobot prints "Loading weights from local directory"
                policy = get_policy_class(config.type).from_pretrained(pretrained, config=config)
        except Exception as exc:  # truncated or foreign weights (SafetensorError, shape mismatches)
            raise ValueError(f"{pretrained / 'model.safetensors'}: the weights do not load "
                             f"({_first_line(exc)})") from exc
        policy.to(device)
        policy.eval()
        try:
            preprocessor, postprocessor = make_pre_post_processors(
                config, pretrained_path=str(pretrained),
                preprocessor_overrides={"device_processor": {"device": device}})
        except Exception as exc:
            raise ValueError(f"{pretrained}: the processor files do not load ({_first_line(exc)})") from exc
        return cls(policy, preprocessor, postprocessor, pretrained, device=device, seed=seed,
                   action_frame=read_action_frame(pretrained))

    def reset(self) -> None:
        """Forget any state between attempts (the policy's queues; stateful processor steps; the
        diffusion noise generator is re-seeded)."""
        self._generator.manual_seed(self.seed)
        self.policy.reset()
        self.preprocessor.reset()
        self.postprocessor.reset()

    def observation(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray,
                    masks: np.ndarray | None = None) -> dict[str, Any]:
        """The raw observation batch (before the preprocessor): images float (1, 3, H, W) in [0, 1]
        at the policy input size, state (1, 7), environment_state (1, 8) for hp-act."""
        torch = self._torch
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"rgb must be H×W×3, got shape {rgb.shape}")
        x_t = np.asarray(x_t, dtype=np.float32).reshape(-1)
        e_t = np.asarray(e_t, dtype=np.float32).reshape(-1)
        if x_t.shape != (7,):
            raise ValueError(f"x_t must have 7 entries, got {x_t.shape[0]}")
        if e_t.shape != (8,):
            raise ValueError(f"e_t must have 8 entries, got {e_t.shape[0]}")
        batch = {IMAGE_KEY: _image_tensor(torch, downscale(_as_uint8(rgb), self.image_shape)),
                 STATE_KEY: torch.from_numpy(x_t)[None]}
        if self.uses_env_state:
            batch[ENV_KEY] = torch.from_numpy(e_t)[None]
        if self.uses_masks:
            if masks is None:
                raise ValueError(f"{self.method} needs the fruit-mask image: call predict(..., masks=...)")
            m = np.asarray(masks)
            if m.ndim == 2:
                m = np.repeat(m[..., None], 3, axis=2)
            if m.dtype == bool or (m.dtype != np.uint8 and m.max() <= 1):
                m = (m > 0).astype(np.uint8) * 255
            batch[MASK_KEY] = _image_tensor(torch, downscale(_as_uint8(m), self.image_shape))
        return batch

    def predict(self, rgb: np.ndarray, x_t: np.ndarray, e_t: np.ndarray,
                masks: np.ndarray | None = None) -> np.ndarray:
        """The chunk of H actions (H×7 float64, per-step displacements, docs/design.md §3) for one observation;
        a chunk-frame policy's prediction is turned into them (:func:`~.action_frames.steps_from_chunk`)."""
        torch = self._torch
        batch = self.observation(rgb, x_t, e_t, masks)
        with torch.inference_mode():
            batch = self.preprocessor(batch)
            if self.policy_type == "diffusion":
                actions = self._diffusion_chunk(batch)
            else:
                actions = self.policy.predict_action_chunk(batch)  # (1, H, 7), normalised
            actions = self.postprocessor(actions)
        chunk = np.asarray(actions[0].detach().cpu().numpy(), dtype=np.float64)
        return steps_from_chunk(chunk) if self.action_frame == "chunk" else chunk

    def _diffusion_chunk(self, batch: dict):
        """Diffusion's chunk (1, n_action_steps, 7), normalised: its state input is (B, n_obs_steps, D)
        (images get their time axis inside LeRobot), the initial noise comes from the driver's
        generator."""
        torch, cfg = self._torch, self.config
        n_obs = int(cfg.n_obs_steps)
        for key in (STATE_KEY, ENV_KEY):
            if key in batch and batch[key].ndim == 2:
                batch[key] = batch[key][:, None].expand(-1, n_obs, -1)
        for key in cfg.image_features:
            if n_obs > 1 and batch[key].ndim == 4:
                batch[key] = batch[key][:, None].expand(-1, n_obs, -1, -1, -1)
        noise = torch.randn((1, int(cfg.horizon), int(cfg.action_feature.shape[0])),
                            generator=self._generator).to(self.device)
        return self.policy.predict_action_chunk(batch, noise=noise)


def _as_uint8(img: np.ndarray) -> np.ndarray:
    if img.dtype == np.uint8:
        return img
    if np.issubdtype(img.dtype, np.floating) and img.size and float(np.nanmax(img)) <= 1.0:
        img = img * 255.0
    return np.clip(np.nan_to_num(img), 0, 255).astype(np.uint8)


def _image_tensor(torch, img: np.ndarray):
    """uint8 H×W×3 → float (1, 3, H, W) in [0, 1], as LeRobot's training loop feeds images."""
    return torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).to(torch.float32).div_(255.0)[None]


__all__ = ["SUPPORTED_TYPES", "LeRobotPolicy"]
