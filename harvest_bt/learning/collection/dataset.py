"""The collected dataset on disk: created or resumed, checkpointed, rolled back after a hard kill.

Files in a collection's folder besides the LeRobot dataset (LeRobot ignores them):

- :data:`CONFIG_FILE` (``collect_config.json``): what the collection was made with (its identity:
  seed, tree, profile, overrides, image shape, the demonstrator's options, …); a resume with other
  settings is refused, so a dataset is one collection.
- :data:`LOG_FILE` (``collect_log.jsonl``): one line per attempt (written by :mod:`.collect`).
- :data:`CHECKPOINT_FILE` (``collect_checkpoint.json``): the state after the last ``finalize()``
  (episodes, frames, the next try, ``info.json``/``stats.json`` and the file list). LeRobot only
  writes the parquet footers in ``finalize()``, so a collection finalizes and re-opens
  (``LeRobotDataset.resume``) every so many kept episodes; a resume after a hard kill rolls the
  dataset back to the checkpoint (:func:`open_collection`), and the tries after it are redone.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any

from harvest_bt.outputs import write_atomic

from .schema import DATASET_FEATURES, FPS, image_shape_of

log = logging.getLogger("harvest_bt.collect")

CONFIG_FILE = "collect_config.json"
LOG_FILE = "collect_log.jsonl"
CHECKPOINT_FILE = "collect_checkpoint.json"
#: dataset parts that are only ever added to between checkpoints (new files after a resume)
_DATA_DIRS = ("data", "videos", "meta/episodes")


def _write_json_atomic(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=1, sort_keys=True))


def _dataset_files(root: Path) -> list[str]:
    files = []
    for sub in _DATA_DIRS:
        d = root / sub
        if d.is_dir():
            files += [p.relative_to(root).as_posix() for p in d.rglob("*") if p.is_file()]
    return sorted(files)


def write_checkpoint(root: Path, next_try: int) -> dict[str, Any]:
    """Snapshot the (finalized) dataset: counts, info/stats text, and the file list."""
    info = json.loads((root / "meta" / "info.json").read_text())
    stats = root / "meta" / "stats.json"
    state = {"episodes": int(info["total_episodes"]), "frames": int(info["total_frames"]), "next_try": int(next_try),
             "info": info, "stats": json.loads(stats.read_text()) if stats.exists() else None,
             "files": _dataset_files(root)}
    _write_json_atomic(root / CHECKPOINT_FILE, state)
    return state


def _restore_checkpoint(root: Path, state: dict[str, Any]) -> list[str]:
    """Roll ``root`` back to ``state`` (after a hard kill); returns the files removed."""
    keep = set(state["files"])
    removed = [f for f in _dataset_files(root) if f not in keep]
    for f in removed:
        (root / f).unlink()
    for sub in _DATA_DIRS:  # empty folders left behind
        d = root / sub
        if d.is_dir():
            for p in sorted(d.rglob("*"), key=lambda p: len(p.parts), reverse=True):
                if p.is_dir() and not any(p.iterdir()):
                    p.rmdir()
    if (root / "images").is_dir():  # staging PNGs of an episode in progress
        shutil.rmtree(root / "images")
    for tmp in root.glob("tmp*"):  # the video encoder's temporary folders
        if tmp.is_dir():
            shutil.rmtree(tmp)
    _write_json_atomic(root / "meta" / "info.json", state["info"])
    if state["stats"] is None:
        (root / "meta" / "stats.json").unlink(missing_ok=True)
    else:
        _write_json_atomic(root / "meta" / "stats.json", state["stats"])
    return removed


def _read_log(root: Path) -> list[dict[str, Any]]:
    path = root / LOG_FILE
    if not path.exists():
        return []
    entries = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line:
            try:
                entries.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a hard kill
                break
    return entries


def _rewrite_log(root: Path, entries: list[dict[str, Any]]) -> None:
    write_atomic(root / LOG_FILE, "".join(json.dumps(e) + "\n" for e in entries))


def open_collection(out_dir: Path, settings: dict[str, Any], identity: dict[str, Any],
                    resume: bool) -> tuple[Any, int, int]:
    """(the LeRobotDataset in write mode, the next try index, the episodes already there) of the
    collection in ``out_dir``: created with :data:`CONFIG_FILE` = ``identity``, or resumed after
    checking that its identity is ``identity`` and rolling back what was written after its last
    checkpoint. ``settings``: the collection's (``repo_id``, ``overwrite``, ``image_shape``,
    ``use_videos``, ``masks``)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    repo_id = settings["repo_id"]
    has_dataset = (out_dir / "meta" / "info.json").exists()
    if has_dataset and not resume:
        if not settings["overwrite"]:
            raise FileExistsError(f"{out_dir} already holds a dataset: resume it, or pass overwrite=True "
                                  f"to start over (deletes it)")
        shutil.rmtree(out_dir)
        has_dataset = False
    if has_dataset:
        config_path = out_dir / CONFIG_FILE
        if not config_path.exists():
            raise ValueError(f"{out_dir} holds a LeRobot dataset that harvest-bt did not collect (no {CONFIG_FILE})")
        before = json.loads(config_path.read_text())
        changed = {k: (before.get(k), identity.get(k)) for k in sorted(set(identity) | set(before))
                   if before.get(k) != identity.get(k)}
        if changed:
            what = ", ".join(f"{k}: {a!r} → {b!r}" for k, (a, b) in changed.items())
            raise ValueError(f"{out_dir} was collected with other settings ({what}); resume with the same "
                             f"settings or start a new dataset")
        checkpoint_path = out_dir / CHECKPOINT_FILE
        if not checkpoint_path.exists():
            raise ValueError(f"{out_dir}: no {CHECKPOINT_FILE}: the collection was stopped before its first "
                             f"checkpoint; start over (resume=False, overwrite=True)")
        state = json.loads(checkpoint_path.read_text())
        info = json.loads((out_dir / "meta" / "info.json").read_text())
        if (info["total_episodes"], info["total_frames"]) != (state["episodes"], state["frames"]) \
                or _dataset_files(out_dir) != state["files"]:
            removed = _restore_checkpoint(out_dir, state)
            log.warning("%s was not finalized (hard stop): rolled back to the checkpoint at %d episodes "
                        "(removed %d file(s)); the tries after it are redone", out_dir, state["episodes"], len(removed))
        entries = [e for e in _read_log(out_dir) if e["try"] < state["next_try"]]
        _rewrite_log(out_dir, entries)
        dataset = LeRobotDataset.resume(repo_id, root=out_dir)
        if image_shape_of(dataset.meta.features) != settings["image_shape"]:  # pragma: no cover - guarded by identity
            raise ValueError(f"{out_dir}: images are {image_shape_of(dataset.meta.features)}, not {settings['image_shape']}")
        return dataset, int(state["next_try"]), int(state["episodes"])
    if out_dir.exists():
        if any(out_dir.iterdir()):
            raise FileExistsError(f"{out_dir} exists and is not a harvest-bt dataset; give an empty or new folder")
        out_dir.rmdir()  # LeRobotDataset.create wants to make the folder itself
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS,
                                    features=DATASET_FEATURES(settings["image_shape"], settings["use_videos"],
                                                              masks=bool(settings["masks"])),
                                    root=out_dir, use_videos=bool(settings["use_videos"]))
    _write_json_atomic(out_dir / CONFIG_FILE, identity)
    (out_dir / LOG_FILE).touch()
    write_checkpoint(out_dir, next_try=0)
    return dataset, 0, 0
