"""scripts/few_shot_curve.py's frame subsets: exactly N train frames, nested across N, never a val or
test frame; read back through --real-split."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.splits import load_split, select

ROOT = Path(__file__).resolve().parents[3]


def _script():
    spec = importlib.util.spec_from_file_location("few_shot_curve", ROOT / "scripts" / "few_shot_curve.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_subsets_are_nested_train_frames(tmp_path):
    images = [{"id": i + 1, "file_name": f"DSC_{1000 + i // 3}_crop{i % 3}.jpg", "width": 64, "height": 64} for i in range(30)]
    anns = [{"id": im["id"], "image_id": im["id"], "category_id": 1, "bbox": [1, 1, 9, 9], "area": 81, "iscrowd": 0}
            for im in images]
    labels = tmp_path / "coco.json"
    labels.write_text(json.dumps({"images": images, "annotations": anns, "categories": [{"id": 1, "name": "fruit"}]}))
    split = tmp_path / "split.json"
    parents = [f"DSC_{1000 + p}" for p in range(10)]
    split.write_text(json.dumps({"group_pattern": r"^(DSC_\d+)_", "splits": {"train": parents[:6], "val": parents[6:8],
                                                                             "test": parents[8:]}}))
    script = _script()
    data = load_coco(labels, allow_missing_keypoints=True)
    train = {im.path.name for im in select(data, load_split(split), "train").images}
    chosen = []
    for n in (3, 7, 18):
        path = script.subset_split(labels, None, split, n, seed=0, out=tmp_path)
        names = {im.path.name for im in select(data, load_split(path), "fewshot").images}
        assert len(names) == n and names <= train
        chosen.append(names)
    assert chosen[0] <= chosen[1] <= chosen[2]
