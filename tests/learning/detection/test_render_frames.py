"""render-frames on the sim: the COCO file, its images, depth and poses agree with the sim's ground
truth; a dataset is extended, cut and resumed to the same result as a fresh one (randomised frames
included: the randomisation is a function of (seed, frame index)); the randomisation is recorded,
changes no label with its photometric part or its background photos, and is switched off to the
frames rendered before it."""

from __future__ import annotations

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from harvest_bt.drivers.sim.randomisation import RandomisationRanges
from harvest_bt.learning.detection.coco import load_coco
from harvest_bt.learning.detection.frames import FrameOptions, _canopy_plan, canopy_seed, render_frames
from harvest_bt.session import Session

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


RANDOMISED = replace(VIEWS, default_look_share=0.0)
NO_PHOTOMETRIC = {name: 0.0 for name in RandomisationRanges().as_dict() if name.startswith("p_")}


def _rgb(folder, image) -> np.ndarray:
    return cv2.imread(str(folder / image["file_name"]))[..., ::-1]


def test_off_switch_gives_the_old_frames(tmp_path):
    """--no-randomise: the settings of a dataset rendered before the randomisation (so such a dataset
    resumes), no randomisation records, and the home view exactly as the sim renders that canopy."""
    render_frames(tmp_path / "off", 1, seed=5, options=RANDOMISED, progress=False, randomise=False)
    render_frames(tmp_path / "on", 1, seed=5, options=RANDOMISED, progress=False)
    config = json.loads((tmp_path / "off" / "render_config.json").read_text())
    assert set(config) == {"seed", "profile", "options"}
    off, on = (json.loads((tmp_path / d / "coco.json").read_text()) for d in ("off", "on"))
    assert "randomisation" not in off["images"][0] and "randomisation" in on["images"][0]
    plan = _canopy_plan(5, 0, RANDOMISED)
    session = Session.create("harvest", "sim", params={"max_attempts": RANDOMISED.episode_attempts}).with_config(
        {"layout": None, "layout_params": plan["layout_params"], "appearance": plan["appearance"], "lost_frame_rate": 0.0})
    with session.drivers(seed=plan["layout_seed"]) as drivers:
        rgb = drivers.extras["renderer"].render().rgb
    assert np.array_equal(_rgb(tmp_path / "off", off["images"][0]), rgb)
    assert not np.array_equal(_rgb(tmp_path / "on", on["images"][0]), rgb)
    with pytest.raises(ValueError, match="need the randomisation"):
        render_frames(tmp_path / "x", 1, options=VIEWS, progress=False, randomise=False, backgrounds=tmp_path)


def test_the_randomisation_is_recorded_with_every_range(tmp_path):
    summary = render_frames(tmp_path / "set", 4, seed=3, options=VIEWS, progress=False)
    config = json.loads((tmp_path / "set" / "render_config.json").read_text())
    data = json.loads((tmp_path / "set" / "coco.json").read_text())
    assert config["randomisation"] == {"ranges": RandomisationRanges().as_dict(), "backgrounds": None}
    assert data["info"]["settings"]["randomisation"] == config["randomisation"]
    for image in data["images"]:   # the canopies that keep the default look are not randomised
        assert ("randomisation" in image) == (image["look"] == "randomised")
        if "randomisation" in image:
            assert {"fruit_colour", "sunny", "negatives"} <= set(image["randomisation"]["scene"])
            assert "photometric" in image["randomisation"]["image"]
    assert any(image["look"] == "randomised" for image in data["images"])
    sizes = data["info"]["fruit_size_px"]
    roots = np.sqrt([a["area"] for a in data["annotations"]])
    assert sizes == summary["fruit_size_px"] and sizes["n"] == len(roots) and sizes["image_width"] == [640]
    assert sizes["median"] == pytest.approx(np.median(roots), abs=0.05)


def test_photometric_transforms_and_backgrounds_leave_the_labels(tmp_path):
    """The same canopies with no photometric transform and no photo, and with every transform and a
    photo behind every frame: the same annotations, other pixels; the photos are recorded."""
    photos = tmp_path / "photos"
    (photos / "sub").mkdir(parents=True)
    for name, colour in (("a.jpg", (200, 60, 30)), ("sub/b.png", (30, 90, 200))):
        cv2.imwrite(str(photos / name), np.full((200, 300, 3), colour, np.uint8))
    plain = RandomisationRanges.from_dict(NO_PHOTOMETRIC)
    everything = RandomisationRanges.from_dict({**{k: 1.0 for k in NO_PHOTOMETRIC}, "background_share": 1.0})
    render_frames(tmp_path / "plain", 2, seed=2, options=RANDOMISED, progress=False, ranges=plain)
    render_frames(tmp_path / "photo", 2, seed=2, options=RANDOMISED, progress=False, ranges=everything,
                  backgrounds=photos)
    a, b = (json.loads((tmp_path / d / "coco.json").read_text()) for d in ("plain", "photo"))
    assert a["annotations"] == b["annotations"] and len(a["annotations"]) > 0
    assert b["info"]["settings"]["randomisation"]["backgrounds"]["files"] == ["a.jpg", "sub/b.png"]
    for image_a, image_b in zip(a["images"], b["images"]):
        assert image_a["randomisation"]["image"] == {"photometric": {}}
        assert image_b["randomisation"]["image"]["background"]["file"] in {"a.jpg", "b.png"}
        assert len(image_b["randomisation"]["image"]["photometric"]) >= 9
        assert image_a["randomisation"]["scene"] == image_b["randomisation"]["scene"]
        assert not np.array_equal(_rgb(tmp_path / "plain", image_a), _rgb(tmp_path / "photo", image_b))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no images"):
        render_frames(tmp_path / "e", 1, options=VIEWS, progress=False, backgrounds=tmp_path / "empty")
    with pytest.raises(ValueError, match="not a folder"):
        render_frames(tmp_path / "e", 1, options=VIEWS, progress=False, backgrounds=tmp_path / "none")
