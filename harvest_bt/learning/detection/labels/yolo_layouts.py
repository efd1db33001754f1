"""Where a YOLO export keeps its class names, its images and their label files.

Three layouts, told apart by the file that names the classes:

- **Ultralytics** (``data.yaml``; Roboflow's and CVAT's "Ultralytics YOLO" exports too): ``names``
  (a list, or a mapping index → name), ``path`` the dataset's root (as written, relative to the
  data.yaml's folder; else that folder — a ``path`` from another machine is common), and per split
  (``train``, ``val``, ``test``) a folder of images, a ``.txt`` list of images, or a list of either,
  relative to the root (an entry ``../x`` that does not exist is read as ``x``, as Ultralytics does
  for Roboflow's ``../train/images``). List lines are relative to the list's folder, else the root.
  An image's labels are at its path with the last ``/images/`` made ``/labels/`` and the suffix
  ``.txt`` (the same path with ``.txt`` when there is no ``images`` folder). ``kpt_shape`` (``[1, 2]``
  or ``[1, 3]``: one keypoint, the harvest point) marks a pose set; ``flip_idx``, if given, is ``[0]``.
- **CVAT "YOLO 1.1"** (darknet's): ``obj.names`` (a name a line), ``obj.data`` (``train = train.txt``,
  ``valid = valid.txt``), the lists naming ``obj_<subset>_data/<image>`` (older exports:
  ``data/obj_<subset>_data/…``) and the labels beside them (``<image>.txt``). An export without images
  takes them from ``images`` (by their path under ``obj_<subset>_data/``, else their name).
- **Label Studio**'s YOLO export: ``classes.txt``, ``images/``, ``labels/`` (and ``notes.json``);
  ``labels/<name>.txt`` for ``images/<name>.<ext>``; one split.

``images`` (``--images``) replaces the images' folder: the root of an Ultralytics set, where a CVAT
export's images are, Label Studio's ``images/``. A split that is asked for and absent, or several
splits and none asked for, is an error: a set read whole by default would mix training and
validation frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from .images import find_image, list_images
from .shared import fail, text_lines

#: the files that mark each layout, in the order :func:`find_layout` looks for them
ULTRALYTICS, CVAT_NAMES, CVAT_DATA, LABEL_STUDIO = "data.yaml", "obj.names", "obj.data", "classes.txt"
ULTRALYTICS_SPLITS = ("train", "val", "test")


@dataclass(frozen=True)
class Frame:
    """An image, its label file (which may not exist: no fruits) and what named it, for messages."""

    image: Path
    labels: Path
    named_by: str


@dataclass(frozen=True)
class YoloLayout:
    """A YOLO set's classes, keypoint shape (None: no keypoints) and the frames of one split."""

    path: Path
    names: dict[int, str]
    kpt_shape: tuple[int, int] | None
    frames: list[Frame]
    split: str | None


def find_layout(source: Path, images: Path | None, split: str | None) -> YoloLayout:
    """The layout at ``source`` (a data.yaml or other ``.yaml``, a CVAT or Label Studio marker file,
    or the folder that holds one; module doc)."""
    readers = {CVAT_NAMES: _cvat, CVAT_DATA: _cvat, LABEL_STUDIO: _label_studio}
    if source.is_file():
        if source.suffix.lower() in (".yaml", ".yml"):
            return _ultralytics(source, images, split)
        if source.name in readers:
            return readers[source.name](source.parent, images, split)
        raise fail(source, f"not a YOLO set's file ({ULTRALYTICS}, {CVAT_NAMES}, {CVAT_DATA} or {LABEL_STUDIO})")
    if (source / ULTRALYTICS).is_file():
        return _ultralytics(source / ULTRALYTICS, images, split)
    marker = next((name for name in readers if (source / name).is_file()), None)
    if marker is None:
        raise fail(source, f"not a YOLO set: no {ULTRALYTICS}, {CVAT_NAMES}, {CVAT_DATA} or {LABEL_STUDIO}")
    return readers[marker](source, images, split)


def label_path(image: Path) -> Path:
    """Ultralytics' label file of ``image``: the last ``/images/`` of its path made ``/labels/``,
    the suffix ``.txt``."""
    parts = image.parts
    if "images" in parts[:-1]:
        i = len(parts) - 2 - parts[:-1][::-1].index("images")
        image = Path(*parts[:i], "labels", *parts[i + 1:])
    return image.with_suffix(".txt")


def _pick_split(path: Path, splits: list[str], split: str | None) -> str:
    if split is None:
        if len(splits) != 1:
            raise fail(path, f"has the splits {', '.join(splits)}: choose one (--subset)" if splits
                       else "names no split")
        return splits[0]
    if split not in splits:
        raise fail(path, f"no split {split!r} (it has {', '.join(splits) or 'none'})")
    return split


def _name_list(path: Path) -> dict[int, str]:
    names = text_lines(path)
    if not names or not all(names):
        raise fail(path, "needs one class name a line" if not names else f"line {names.index('') + 1}: no class name")
    return dict(enumerate(names))


# --- Ultralytics -----------------------------------------------------------------------------------

def _ultralytics(path: Path, images: Path | None, split: str | None) -> YoloLayout:
    import yaml

    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise fail(path, f"cannot be read ({e})") from None
    except yaml.YAMLError as e:
        raise fail(path, f"not YAML ({getattr(e, 'problem', None) or str(e).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise fail(path, "not a data.yaml (a mapping with names and train/val/test)")
    names = _yaml_names(path, data.get("names"))
    kpt_shape = _kpt_shape(path, data)
    root = images if images is not None else _root(path, data.get("path"))
    name = _pick_split(path, [k for k in ULTRALYTICS_SPLITS if data.get(k)], split)
    entries = data[name] if isinstance(data[name], list) else [data[name]]
    frames = [frame for entry in entries for frame in _split_frames(path, root, name, entry)]
    return YoloLayout(path, names, kpt_shape, frames, name)


def _yaml_names(path: Path, names: Any) -> dict[int, str]:
    if isinstance(names, list):
        names = dict(enumerate(names))
    if not isinstance(names, dict) or not names:
        raise fail(path, "names: expected the class names, a list or a mapping index → name")
    try:
        out = {int(k): str(v) for k, v in names.items()}
    except (TypeError, ValueError):
        raise fail(path, f"names: the indices must be integers, got {list(names)[:5]}") from None
    if sorted(out) != list(range(len(out))):
        raise fail(path, f"names: the indices must be 0 to {len(out) - 1}, got {sorted(out)[:8]}")
    return out


def _kpt_shape(path: Path, data: dict[str, Any]) -> tuple[int, int] | None:
    shape = data.get("kpt_shape")
    if shape is None:
        return None
    if shape not in ([1, 2], [1, 3]):
        raise fail(path, f"kpt_shape: expected [1, 2] or [1, 3] (one keypoint, the harvest point), got {shape!r}")
    if data.get("flip_idx") not in (None, [0]):
        raise fail(path, f"flip_idx: expected [0] (the one keypoint flips onto itself), got {data['flip_idx']!r}")
    return (shape[0], shape[1])


def _root(path: Path, given: Any) -> Path:
    if given in (None, ""):
        return path.parent
    root = path.parent / str(given)
    return root if root.is_dir() else path.parent


def _split_frames(path: Path, root: Path, name: str, entry: Any) -> list[Frame]:
    if not isinstance(entry, str):
        raise fail(path, f"{name}: expected a folder or a .txt list of images, got {entry!r}")
    where = root / entry
    if not where.exists() and entry.startswith("../"):
        where = root / entry[3:]
    if where.is_dir():
        return [Frame(image, label_path(image), f"{path} ({name}: {entry})") for image in list_images(where)]
    if where.is_file() and where.suffix.lower() == ".txt":
        frames = []
        for n, line in enumerate(text_lines(where), 1):
            if line:
                listed = Path(line[2:]) if line.startswith("./") else Path(line)
                image = find_image([where.parent / listed, root / listed])
                frames.append(Frame(image, label_path(image), f"{where} line {n}"))
        return frames
    raise fail(path, f"{name}: {entry} is not a folder of images or a .txt list of them (looked for {where})")


# --- CVAT YOLO 1.1 ---------------------------------------------------------------------------------

def _cvat(root: Path, images: Path | None, split: str | None) -> YoloLayout:
    settings = {"names": CVAT_NAMES}
    if (root / CVAT_DATA).is_file():
        for n, line in enumerate(text_lines(root / CVAT_DATA), 1):
            key, sep, value = line.partition("=")
            if line and not line.startswith("#") and not sep:
                raise fail(root / CVAT_DATA, f"line {n}: expected key = value, got {line[:60]!r}")
            if sep:
                settings[key.strip()] = value.strip()
    elif (root / "train.txt").is_file():
        settings["train"] = "train.txt"
    names_file = _in_export(root, settings["names"])
    names = _name_list(names_file)
    lists = {key: value for key, value in settings.items() if key not in ("classes", "names", "backup")}
    name = _pick_split(root / CVAT_DATA, list(lists), split)
    listing = _in_export(root, lists[name])
    frames = []
    for n, line in enumerate(text_lines(listing), 1):
        if line:
            listed = _in_export(root, line)
            under = PurePosixPath(*PurePosixPath(_strip_data(line)).parts[1:])  # below obj_<subset>_data/
            candidates = [images / under, images / listed.name] if images is not None else [listed]
            frames.append(Frame(find_image(candidates), listed.with_suffix(".txt"), f"{listing} line {n}"))
    return YoloLayout(names_file, names, None, frames, name)


def _strip_data(name: str) -> str:
    """A darknet path without its ``data/`` prefix (the folder the export was meant to unpack into)."""
    return name[len("data/"):] if name.startswith("data/") else name


def _in_export(root: Path, name: str) -> Path:
    return root / name if (root / name).exists() else root / _strip_data(name)


# --- Label Studio ----------------------------------------------------------------------------------

def _label_studio(root: Path, images: Path | None, split: str | None) -> YoloLayout:
    if split is not None:
        raise fail(root, f"split {split!r}: a Label Studio YOLO export has one split")
    folder = images if images is not None else root / "images"
    if not folder.is_dir():
        raise fail(root, f"no images folder ({folder})")
    frames = [Frame(image, (root / "labels" / image.relative_to(folder)).with_suffix(".txt"), str(folder))
              for image in list_images(folder)]
    return YoloLayout(root / LABEL_STUDIO, _name_list(root / LABEL_STUDIO), None, frames, None)
