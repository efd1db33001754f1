"""Finding a label's image on disk and reading its size.

Label files name their images loosely: a tool's upload path (``/data/upload/1/a.jpg``), a path
inside an export that was unpacked elsewhere (``data/obj_train_data/a.jpg``), a bare file name. A
reader offers the places an image may be, best first; the first that exists is taken, else the best
(the error then comes where the image is read). Sizes are read with OpenCV exactly as training reads
the image (``data.read_rgb``: EXIF orientation applied), so normalised coordinates scale by the size
the network will see.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .shared import fail

#: the image files looked for in a folder (compared in lower case): what OpenCV reads
IMAGE_SUFFIXES = (".bmp", ".jpg", ".jpeg", ".png", ".tif", ".tiff", ".webp")


def find_image(candidates: Sequence[Path]) -> Path:
    """The first of ``candidates`` that is a file, else the first."""
    return next((p for p in candidates if p.is_file()), candidates[0])


def list_images(folder: Path) -> list[Path]:
    """The image files under ``folder``, recursively, in name order (hidden names passed over)."""
    return sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                  and not any(part.startswith(".") for part in p.relative_to(folder).parts))


def image_size(path: Path, named_by: str) -> tuple[int, int]:
    """(height, width) of the image at ``path``; an error naming it and ``named_by`` (the label that
    needs it) when it is missing or not an image."""
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise fail(path, f"missing or not an image (named by {named_by}; its size is needed to place the labels)")
    return int(image.shape[0]), int(image.shape[1])
