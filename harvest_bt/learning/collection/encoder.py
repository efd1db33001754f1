"""The AV1 encoder kept to errors while the episodes are encoded (it prints a banner per episode)."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_video_encoder() -> Iterator[None]:
    """``SVT_LOG=1`` (errors only) while inside, unless it is set already: the AV1 encoder prints its
    banner for every episode otherwise. The environment is restored on the way out."""
    if "SVT_LOG" in os.environ:
        yield
        return
    os.environ["SVT_LOG"] = "1"
    try:
        yield
    finally:
        os.environ.pop("SVT_LOG", None)
