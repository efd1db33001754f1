"""render-frames on the sim: the COCO file, its images, depth and poses agree with the sim's ground
truth; a dataset is extended, cut and resumed to the same result as a fresh one."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.frames import FrameOptions, canopy_seed, render_frames

VIEWS = FrameOptions(frames_per_canopy=2, episode_share=0.0, default_look_share=0.5)


def test_frames_their_annotations_depth_and_poses(tmp_path):
    out = tmp_path / "set"
    summary = render_frames(out, 4, seed=3, options=VIEWS, progress=False)
    assert summary["frames"] == 4 and not (out / "frames.partial.jsonl").exists()
    data = load_coco(out / "coco.json")
    assert len(data.images) == 4 and data.layout_seeds() == {canopy_seed(3, 0), canopy_seed(3, 1)}
    assert [im.extra["source"] for im in data.images] == ["home", "approach"] * 2
    assert data.n_annotations > 0
    for image in data.images:
        rgb = cv2.imread(str(image.path))
        depth = cv2.imread(str(image.depth_path()), cv2.IMREAD_UNCHANGED)
        assert rgb.shape == (480, 640, 3) and depth.dtype == np.uint16 and depth.shape == (480, 640)
        K = image.extra["intrinsics"]
        T = np.array(image.extra["camera_pose"])
        assert T.shape == (4, 4) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-5)
        for ann in image.annotations:
            m = ann.mask(480, 640)
            assert m.sum() >= VIEWS.min_pixels and 0.0 <= ann.extra["occlusion"] <= 1.0
            u, v, vis = ann.keypoint
            p = np.array(ann.extra["harvest_point_camera"])
            if vis:   # the keypoint is the camera-frame point projected with the intrinsics
                assert u == pytest.approx(K["fx"] * p[0] / p[2] + K["cx"], abs=0.02)
                assert v == pytest.approx(K["fy"] * p[1] / p[2] + K["cy"], abs=0.02)
            if vis == 2:  # visible: on the fruit's own mask, and the depth there is the fruit's
                assert m[int(round(v)), int(round(u))]
                d = depth[int(round(v)), int(round(u))] * 1e-3
                assert d == 0 or abs(d - p[2]) < 0.03
            if vis == 0:
                assert (u, v) == (0.0, 0.0)


def test_extend_cut_and_resume_give_the_fresh_dataset(tmp_path):
    fresh = tmp_path / "fresh"
    render_frames(fresh, 5, seed=1, options=VIEWS, progress=False)
    grown = tmp_path / "grown"
    render_frames(grown, 2, seed=1, options=VIEWS, progress=False)
    render_frames(grown, 6, seed=1, options=VIEWS, progress=False)
    render_frames(grown, 5, seed=1, options=VIEWS, progress=False)   # cut: the last canopy is made again
    a, b = json.loads((fresh / "coco.json").read_text()), json.loads((grown / "coco.json").read_text())
    assert a["images"] == b["images"] and a["annotations"] == b["annotations"]
    for image in a["images"]:
        assert (fresh / image["file_name"]).read_bytes() == (grown / image["file_name"]).read_bytes()
    # an interrupted call leaves the finished canopies in the partial log; the next one goes on
    partial = tmp_path / "partial"
    render_frames(partial, 2, seed=1, options=VIEWS, progress=False)
    record = json.loads((partial / "coco.json").read_text())
    (partial / "coco.json").unlink()
    lines = []
    for image, ann in zip(record["images"], [[x for x in record["annotations"] if x["image_id"] == im["id"]]
                                              for im in record["images"]]):
        lines.append((image, ann))
    (partial / "frames.partial.jsonl").write_text(json.dumps({"canopy": 0, "images": [
        {k: v for k, v in im.items() if k != "id"} for im, _ in lines],
        "annotations": [[{k: v for k, v in x.items() if k not in ("id", "image_id")} for x in anns] for _, anns in lines]})
        + "\n{\"canopy\": 1, \"ima")   # a torn last line
    render_frames(partial, 5, seed=1, options=VIEWS, progress=False)
    c = json.loads((partial / "coco.json").read_text())
    assert c["images"] == a["images"] and c["annotations"] == a["annotations"]


def test_other_settings_in_the_same_folder_are_refused(tmp_path):
    render_frames(tmp_path / "s", 2, seed=1, options=VIEWS, progress=False)
    with pytest.raises(ValueError, match="other settings"):
        render_frames(tmp_path / "s", 2, seed=2, options=VIEWS, progress=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        render_frames(tmp_path / "file", 2, options=VIEWS, progress=False)
    with pytest.raises(ValueError, match="--frames must be ≥ 1"):
        render_frames(tmp_path / "t", 0, options=VIEWS, progress=False)


def test_views_from_a_run_of_the_tree(tmp_path):
    """A canopy whose views come from the harvest tree driven by the scripted demonstrator."""
    options = replace(VIEWS, frames_per_canopy=3, episode_share=1.0, policy_share=0.0, episode_attempts=1)
    render_frames(tmp_path / "run", 3, seed=4, options=options, progress=False)
    data = load_coco(tmp_path / "run" / "coco.json")
    assert [im.extra["source"] for im in data.images] == ["home", "demonstrator", "demonstrator"]
    poses = [np.array(im.extra["camera_pose"]) for im in data.images]
    assert not np.allclose(poses[1], poses[0], atol=1e-3)   # the hand moved
