"""Training through LeRobot, split as LeRobot splits its own (docs/design.md §8).

- configuration per policy family: :mod:`.configuration_act` (hp-act, act-rgb, act-mask),
  :mod:`.configuration_diffusion`, :mod:`.configuration_smolvla`; what they share (the method table,
  the checked input features) in :mod:`.configuration`; :func:`.factory.make_config` picks one by method;
- :mod:`.normalization`: the normalisation mapping and the statistics the processors are made with;
- :mod:`.data`: the training dataset (LeRobot's, its action chunks gathered from memory);
- :mod:`.optim`: LeRobot's optimiser presets with torch's fused kernels;
- :mod:`.train`: the training loop, LeRobot's checkpoints, resume and fine-tuning;
- :mod:`.export`: the compact shipping copy of a checkpoint;
- :mod:`.hf_cache`: the local Hugging Face cache, searched on disk (SmolVLA's VLM).

A trained checkpoint is run by :mod:`harvest_bt.policy`, which imports nothing from here.
"""
