"""The config per method (harvest_bt.learning.training.configuration_*, .factory): the inputs each
method takes from a dataset, LeRobot defaults overridden, what is refused."""

from __future__ import annotations

import pytest

from harvest_bt.learning.training.factory import make_config
from harvest_bt.policy.checkpoints import method_of
from harvest_bt.policy.features import ENV_KEY, IMAGE_KEY, MASK_KEY, STATE_KEY

from tiny_lerobot import SHAPE, features


@pytest.fixture(scope="module")
def meta():
    """The tiny dataset's feature dict (what make_config reads of a dataset's metadata)."""
    return features()


def test_hp_act_config_normalises_every_feature_type_and_downloads_nothing(meta):
    cfg = make_config("hp-act", meta)
    from lerobot.configs.types import FeatureType, NormalizationMode

    assert set(cfg.input_features) == {IMAGE_KEY, STATE_KEY, ENV_KEY}
    assert cfg.env_state_feature.type is FeatureType.ENV and cfg.env_state_feature.shape == (8,)
    assert cfg.input_features[IMAGE_KEY].shape == (3, *SHAPE)
    for t in ("VISUAL", "STATE", "ENV", "ACTION"):
        assert cfg.normalization_mapping[t] == NormalizationMode.MEAN_STD
    assert cfg.push_to_hub is False and cfg.pretrained_backbone_weights is None
    assert cfg.device == "cpu" and (cfg.chunk_size, cfg.n_action_steps) == (100, 50)
    assert method_of(cfg) == "hp-act"


def test_act_rgb_drops_environment_state(meta):
    cfg = make_config("act-rgb", meta)
    assert ENV_KEY not in cfg.input_features and cfg.env_state_feature is None
    assert method_of(cfg) == "act-rgb"


def test_act_mask_needs_the_mask_image_feature(meta, tmp_path):
    with pytest.raises(ValueError, match="act-mask needs the mask image feature in the dataset"):
        make_config("act-mask", meta)
    cfg = make_config("act-mask", features(masks=True))
    assert set(cfg.input_features) == {IMAGE_KEY, MASK_KEY, STATE_KEY}


def test_config_rejects_unknown_methods_and_wrong_resolutions(meta):
    with pytest.raises(ValueError, match="unknown ACT method"):
        make_config("act-depth", meta)
    with pytest.raises(ValueError, match="48×64"):
        make_config("hp-act", meta, image_shape=(96, 128))
    assert make_config("hp-act", meta, image_shape=(48, 64, 3)).input_features[IMAGE_KEY].shape == (3, 48, 64)
    with pytest.raises(ValueError, match="pretrained_backbone_weights"):
        make_config("hp-act", meta, pretrained_backbone_weights="ResNet18_Weights.IMAGENET1K_V1")
