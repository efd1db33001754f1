"""The policy run-time: what ``harvest-bt run`` needs to load and query a trained checkpoint
(docs/design.md §6, §8), apart from training.

- :mod:`.features`: the observation and action keys a checkpoint's inputs are named by, the policy
  input resolution, :func:`~.features.downscale` and :func:`~.features.mask_image` (the same pixels
  at recording and at run time);
- :mod:`.action_frames`: what a checkpoint's action chunk is relative to, and its conversion to the
  per-step actions the tree executes;
- :mod:`.checkpoints`: the shipped checkpoints (``shipped:NAME``), checkpoint directories and
  training runs resolved to a ``pretrained_model`` folder, the method a checkpoint was made for;
- :mod:`.lerobot`: :class:`~.lerobot.LeRobotPolicy`, a checkpoint behind the ``Policy`` protocol.

Nothing here imports training, collection or evaluation code (:mod:`harvest_bt.learning` sits on
top of this package), a driver or a leaf. torch and LeRobot are imported inside the functions that
use them, so importing this package stays cheap (``harvest-bt validate``).

LeRobot warns at import, with torchcodec's whole loading traceback, that it falls back to PyAV
(torchcodec finds no system FFmpeg here; PyAV works): harmless, so that one logger is kept to errors.
"""

import logging

logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
