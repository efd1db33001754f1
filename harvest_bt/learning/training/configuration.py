"""What every method's config is built from: the dataset features a method takes, checked.

The method table (:data:`METHOD_INPUTS`: method → the dataset keys it feeds the policy) is here; a
config per policy family is built by :mod:`.configuration_act`, :mod:`.configuration_diffusion` and
:mod:`.configuration_smolvla`, and :func:`~.factory.make_config` picks one by method.
"""

from __future__ import annotations

from typing import Any

from harvest_bt.policy.checkpoints import ALL_METHODS
from harvest_bt.policy.features import ACTION_KEY, ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY

#: Tag stored in the config (``config.tags``, next to the method's name) so a checkpoint says which
#: method it is (:func:`harvest_bt.policy.checkpoints.method_of`).
TAG = "harvest-bt"

#: The dataset keys each method feeds the policy.
METHOD_INPUTS: dict[str, tuple[str, ...]] = {
    "hp-act": (IMAGE_KEY, STATE_KEY, ENV_KEY),
    "act-rgb": (IMAGE_KEY, STATE_KEY),
    "act-mask": (IMAGE_KEY, MASK_KEY, STATE_KEY),
    "diffusion": (IMAGE_KEY, STATE_KEY),
    "smolvla": (IMAGE_KEY, STATE_KEY),
}


def method_inputs(method: str) -> tuple[str, ...]:
    """The dataset keys a method feeds the policy."""
    if method not in METHOD_INPUTS:
        raise ValueError(f"unknown ACT method {method!r}: expected one of {', '.join(ALL_METHODS)}")
    return METHOD_INPUTS[method]


def image_hw(image_shape: Any) -> tuple[int, int]:
    """(H, W) from (H, W), (H, W, 3) or (3, H, W)."""
    s = tuple(int(v) for v in image_shape)
    if len(s) == 2:
        return s
    if len(s) == 3 and s[2] == 3:
        return s[0], s[1]
    if len(s) == 3 and s[0] == 3:
        return s[1], s[2]
    raise ValueError(f"image_shape must be (H, W), (H, W, 3) or (3, H, W), got {image_shape}")


def features_of(dataset_meta: Any) -> dict[str, dict]:
    """The LeRobot feature dict of a ``LeRobotDatasetMetadata``, a ``LeRobotDataset`` or a plain dict."""
    if isinstance(dataset_meta, dict):
        return dataset_meta
    meta = getattr(dataset_meta, "meta", dataset_meta)
    features = getattr(meta, "features", None)
    if not isinstance(features, dict):
        raise TypeError(f"expected LeRobot dataset metadata or a feature dict, got {type(dataset_meta).__name__}")
    return features


def action_output() -> dict[str, Any]:
    """The policy's output feature: the 7-D action."""
    from lerobot.configs.types import FeatureType, PolicyFeature

    return {ACTION_KEY: PolicyFeature(type=FeatureType.ACTION, shape=(7,))}


def method_input_features(method: str, dataset_meta: Any, image_shape: Any = None) -> dict[str, Any]:
    """The checked LeRobot input features a method takes from a dataset."""
    from lerobot.configs.types import FeatureType
    from lerobot.utils.feature_utils import dataset_to_policy_features

    keys = method_inputs(method)
    features = features_of(dataset_meta)
    if method == "act-mask" and MASK_KEY not in features:
        raise ValueError("act-mask needs the mask image feature in the dataset "
                         f"({MASK_KEY!r}, H×W×3 like the RGB); this dataset has none")
    for key in (*keys, ACTION_KEY):
        if key not in features:
            raise ValueError(f"dataset has no {key!r} feature, which method {method!r} needs "
                             f"(it has: {', '.join(sorted(features))})")
    policy_features = dataset_to_policy_features(features)
    inputs = {k: policy_features[k] for k in keys}
    if inputs[STATE_KEY].shape != (7,) or policy_features[ACTION_KEY].shape != (7,):
        raise ValueError(f"expected observation.state (7,) and action (7,), got "
                         f"{inputs[STATE_KEY].shape} and {policy_features[ACTION_KEY].shape}")
    if ENV_KEY in inputs and inputs[ENV_KEY].shape != (8,):
        raise ValueError(f"expected observation.environment_state (8,), got {inputs[ENV_KEY].shape}")
    if ENV_KEY in inputs and inputs[ENV_KEY].type is not FeatureType.ENV:
        raise ValueError("observation.environment_state is not typed ENV by LeRobot")
    img = inputs[IMAGE_KEY].shape  # (3, H, W)
    if image_shape is not None and image_hw(image_shape) != (img[1], img[2]):
        raise ValueError(f"dataset images are {img[1]}×{img[2]} but image_shape is "
                         f"{image_hw(image_shape)[0]}×{image_hw(image_shape)[1]}: the dataset stores frames at the "
                         "policy input resolution")
    for k in keys:
        if inputs[k].type is FeatureType.VISUAL and inputs[k].shape != img:
            raise ValueError(f"{k} is {inputs[k].shape}, LeRobot ACT needs every image as {img}")
    return inputs
