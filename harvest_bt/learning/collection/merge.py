"""Merging collected datasets into one training set (LeRobot's ``aggregate_datasets``).

Recovery demonstrations (``collect --learner``) are trained on together with the ordinary ones; a
training run reads one LeRobotDataset, so the collections are merged first. LeRobot does the copy
(episodes re-indexed in the order given, videos and parquet files packed, statistics recomputed from
the sources'); here the sources are checked first, so a mismatch is one line naming the dataset and
the feature rather than LeRobot's dump of both feature dictionaries, and ``merge_config.json`` next
to the result says what it was made from (each source's path, episodes, frames and its
``collect_config.json``).

LeRobot 0.6.1's ``aggregate_datasets`` packs the sources' episode-metadata files into as few files as
fit but offsets their ``meta/episodes/{chunk,file}_index`` columns as if each had been copied on its
own (its data indices were fixed upstream, huggingface/lerobot#2861; these were not), so a merged
dataset names metadata files that do not exist. Training reads every file and never notices, but
merging that dataset again fails on the first missing file. The merge here rewrites those two
columns to the file each row is in (:func:`repair_episode_index`), and a source whose columns name
missing files (a merge made before this repair) is refused in one line naming it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from harvest_bt.outputs import write_atomic

from .schema import REPO_ID

MERGE_FILE = "merge_config.json"
COLLECT_CONFIG = "collect_config.json"


@dataclass
class MergeReport:
    out_dir: Path
    sources: list[dict]
    episodes: int
    frames: int

    def __str__(self) -> str:
        parts = ", ".join(f"{s['path']} ({s['episodes']} episodes)" for s in self.sources)
        return f"merged {parts} into {self.out_dir}: {self.episodes} episodes, {self.frames} frames"


def _shape_of(feature: dict) -> tuple:
    return (feature.get("dtype"), tuple(feature.get("shape") or ()))


def check_mergeable(metas: list, roots: list[Path]) -> None:
    """A one-line ValueError naming the first source whose fps or features (names, dtypes, shapes)
    differ from the first source's."""
    first, base = metas[0], roots[0]
    for meta, root in zip(metas[1:], roots[1:], strict=True):
        if meta.fps != first.fps:
            raise ValueError(f"{root} is at {meta.fps} fps, {base} at {first.fps}: datasets to merge need one fps")
        a, b = first.features, meta.features
        if set(a) != set(b):
            only = sorted(set(a) ^ set(b))
            raise ValueError(f"{root} and {base} have different features ({', '.join(only)} in only one): "
                             f"collect them with the same options (e.g. both with or both without masks)")
        for key in sorted(a):
            if _shape_of(a[key]) != _shape_of(b[key]):
                raise ValueError(f"{root}: feature {key!r} is {_shape_of(b[key])}, in {base} {_shape_of(a[key])}")


_META_COLUMNS = ("meta/episodes/chunk_index", "meta/episodes/file_index")


def _episode_files(root: Path) -> list[tuple[Path, int, int]]:
    """The episode-metadata parquet files of the dataset at ``root`` with their (chunk, file) indices."""
    out = []
    for path in sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        out.append((path, int(path.parent.name.split("-")[1]), int(path.stem.split("-")[1])))
    return out


def check_episode_index(root: Path) -> None:
    """A one-line ValueError when the episode metadata of ``root`` names files it does not have."""
    import pyarrow.parquet as pq

    files = _episode_files(root)
    present = {(chunk, file) for _, chunk, file in files}
    for path, _, _ in files:
        table = pq.read_table(path, columns=list(_META_COLUMNS))
        named = set(zip(*(table.column(c).to_pylist() for c in _META_COLUMNS), strict=True))
        if named - present:
            chunk, file = min(named - present)
            raise ValueError(f"{root}: its episode metadata names meta/episodes/chunk-{chunk:03d}/file-{file:03d}"
                             ".parquet, which it does not have (a merge made before harvest-bt repaired LeRobot "
                             "0.6's index): merge its sources instead (its merge_config.json lists them)")


def repair_episode_index(root: Path) -> int:
    """Point every row's ``meta/episodes/{chunk,file}_index`` at the file it is in; the number of
    files rewritten (each atomically, its schema kept)."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    rewritten = 0
    for path, chunk, file in _episode_files(root):
        table = pq.read_table(path)
        if all(v == want for c, want in zip(_META_COLUMNS, (chunk, file), strict=True)
               for v in table.column(c).to_pylist()):
            continue
        for name, value in zip(_META_COLUMNS, (chunk, file), strict=True):
            column = table.column(name)
            table = table.set_column(table.schema.get_field_index(name), table.schema.field(name),
                                     pa.array([value] * len(table), type=column.type))
        buffer = io.BytesIO()
        pq.write_table(table, buffer)
        write_atomic(path, buffer.getvalue())
        rewritten += 1
    return rewritten


def merge_datasets(sources: list[Path], out_dir: Path, repo_id: str = REPO_ID) -> MergeReport:
    """Merge the LeRobotDatasets at ``sources`` (in that order) into a new one at ``out_dir``."""
    from lerobot.datasets.aggregate import aggregate_datasets
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    roots = [Path(s).expanduser().resolve() for s in sources]
    out_dir = Path(out_dir).expanduser().resolve()
    if len(roots) < 2:
        raise ValueError("merge needs at least two datasets")
    for root in roots:
        if not (root / "meta" / "info.json").is_file():
            raise FileNotFoundError(f"no LeRobotDataset at {root} (meta/info.json missing)")
    if len(set(roots)) != len(roots):
        raise ValueError("a dataset is given twice")
    if out_dir.exists():
        raise FileExistsError(f"{out_dir} exists: the merged dataset needs a new directory")
    if out_dir in roots or any(out_dir.is_relative_to(r) for r in roots):
        raise ValueError(f"{out_dir} is inside a source dataset")
    metas = [LeRobotDatasetMetadata(repo_id, root=r) for r in roots]
    check_mergeable(metas, roots)
    for root in roots:
        check_episode_index(root)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    aggregate_datasets(repo_ids=[repo_id] * len(roots), aggr_repo_id=repo_id, roots=roots, aggr_root=out_dir)
    repair_episode_index(out_dir)
    sources_info = []
    for root, meta in zip(roots, metas, strict=True):
        collect_config = root / COLLECT_CONFIG
        sources_info.append({"path": str(root), "episodes": int(meta.total_episodes), "frames": int(meta.total_frames),
                             "collect_config": json.loads(collect_config.read_text()) if collect_config.is_file() else None})
    merged = LeRobotDatasetMetadata(repo_id, root=out_dir)
    (out_dir / MERGE_FILE).write_text(json.dumps({"sources": sources_info}, indent=1) + "\n")
    return MergeReport(out_dir=out_dir, sources=sources_info, episodes=int(merged.total_episodes),
                       frames=int(merged.total_frames))
