"""Learning: the demonstration dataset schema, its recorder, the `collect` pipeline, training through
LeRobot, the policy driver and the evaluation protocol (DESIGN §8, §9).

LeRobot warns at import, with torchcodec's whole loading traceback, that it falls back to PyAV
(torchcodec finds no system FFmpeg here; PyAV works): harmless, so that one logger is kept to errors.
"""

import logging

logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)
