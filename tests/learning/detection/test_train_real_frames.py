"""Real photographs in train-detector: box-only targets, the evaluator's letterbox into the network's
frame, zoom and flip, the mixing ratio, batches a function of (seed, step, slot), a resume that
repeats an unbroken run and refuses other real data, box-only frames training the box and class
heads, a split keeping the train parents only, and validation on box-only labels by box AP50."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from harvest_bt.cli import main
from harvest_bt.detection.checkpoints import load_detector
from harvest_bt.learning.detection.coco import encode_mask, load_coco, mask_bbox, write_coco
from harvest_bt.learning.detection.data import (BatchOrder, RealFrames, load_batch, real_target_of, target_of)
from harvest_bt.learning.detection.fitting import PAD_GREY, Fit, views
from harvest_bt.learning.detection.train import TrainOptions, train_detector, val_score
from tiny_detector import TINY, disc, write_dataset

#: the real photographs' size: another shape than TINY's 80×64 frame, so the letterbox pads
PW, PH = 120, 72
FRAME = (TINY.max_size, TINY.min_size)
OPTS = dict(batch_size=2, warmup=2, save_every=2, log_every=1, eval_every=3, eval_images=2, lr=1e-3)


def _photo(root, name: str, fruits, rng) -> np.ndarray:
    rgb = np.zeros((PH, PW, 3), np.uint8)
    rgb[:] = (50, 110, 45)
    for (u, v), r in fruits:
        rgb[disc((u, v), r, (PH, PW))] = (225, 125, 25)
    rgb = np.clip(rgb + rng.integers(0, 12, rgb.shape), 0, 255).astype(np.uint8)
    cv2.imwrite(str(root / name), rgb[..., ::-1])
    return rgb


def write_real(root, parents=("P1", "P2", "P3"), crops=2, seed=0):
    """Photos named ``{parent}_c{k}.png``, two fruits each labelled with boxes only: the first with a
    harvest point, the second without one and running off the right edge; the very first photo's
    first fruit has a mask instead. Returns (COCO file, split file)."""
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    images, annotations = [], []
    for parent in parents:
        for k in range(crops):
            name = f"{parent}_c{k}.png"
            fruits = [((30 + rng.uniform(-4, 4), 35 + rng.uniform(-4, 4)), 12.0), ((112.0, 30.0), 10.0)]
            _photo(root, name, fruits, rng)
            image_id = len(images) + 1
            images.append({"id": image_id, "file_name": name, "width": PW, "height": PH})
            for j, ((u, v), r) in enumerate(fruits):
                ann = {"id": len(annotations) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0,
                       "bbox": [u - r, v - r, 2 * r + 1, 2 * r + 1]}
                if j == 0:
                    ann.update(keypoints=[u, v + 0.6 * r, 2], num_keypoints=1)
                    if image_id == 1:
                        mask = disc((u, v), r, (PH, PW))
                        ann.update(segmentation=encode_mask(mask), bbox=mask_bbox(mask))
                annotations.append(ann)
    coco = root / "real.json"
    write_coco(coco, images, annotations, {"description": "tiny real set"})
    split = root / "split.json"
    split.write_text(json.dumps({"group_pattern": r"^(P\d+)_", "splits": {"train": list(parents[:-1]),
                                                                             "val": [parents[-1]]}}))
    return coco, split


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    rendered = write_dataset(root / "rendered", n_images=4)
    real, split = write_real(root / "photos")
    data = json.loads(real.read_text())
    val_ids = {im["id"] for im in data["images"] if im["file_name"].startswith("P3_")}
    write_coco(root / "photos" / "real_val.json", [im for im in data["images"] if im["id"] in val_ids],
               [a for a in data["annotations"] if a["image_id"] in val_ids], {})
    return rendered, real, split, root / "photos" / "real_val.json"


def test_box_only_labels_give_zero_masks_and_clipped_boxes(sets):
    _, real, _, _ = sets
    image = load_coco(real, allow_missing_keypoints=True).images[1]  # box-only fruits
    rgb, t = target_of(image)
    assert rgb.shape == (PH, PW, 3)
    assert t["has_mask"].tolist() == [False, False] and not t["masks"].any()
    assert t["boxes"][1, 2] == PW  # the second fruit's box runs off the right edge: clipped
    assert t["keypoints"][1, 0].tolist() == [0.0, 0.0, 0.0]  # no harvest point: visibility 0
    u, v = t["keypoints"][0, 0, :2]
    assert t["keypoints"][0, 0, 2] == 2 and t["boxes"][0, 0] < u < t["boxes"][0, 2] and t["boxes"][0, 1] < v < t["boxes"][0, 3]


def test_real_frames_are_letterboxed_as_the_evaluator_fits_them(sets):
    """The RGB is fitting.views' letterbox; every label maps back onto the photo's through that view."""
    _, real, _, _ = sets
    image = load_coco(real, allow_missing_keypoints=True).images[0]  # a masked fruit and a box-only one
    rgb, t = real_target_of(image, FRAME)
    photo_rgb, photo_t = target_of(image)
    view = views(photo_rgb, Fit("letterbox", FRAME))[0]
    assert np.array_equal(rgb, view.rgb) and rgb.shape == (FRAME[1], FRAME[0], 3)
    assert (rgb[0] == PAD_GREY).all() and view.offset[1] > 0  # 120×72 into 80×64: grey bands above and below
    for box, photo_box in zip(t["boxes"], photo_t["boxes"]):
        assert np.allclose(view.box_to_photo(box), photo_box, atol=1.6)  # the mask's box: within a frame pixel
    assert np.allclose(view.box_to_photo(t["boxes"][1]), photo_t["boxes"][1], atol=1e-4)  # a label's box: exactly
    assert np.allclose(view.point_to_photo(t["keypoints"][0, 0, :2] - 0.5), photo_t["keypoints"][0, 0, :2] - 0.5, atol=1e-4)
    back = view.mask_to_photo(t["masks"][0].astype(bool))
    truth = photo_t["masks"][0].astype(bool)
    assert t["has_mask"].tolist() == [True, False]
    assert (back & truth).sum() / (back | truth).sum() > 0.85


def test_zoom_crops_or_pads_and_flip_mirrors(sets):
    _, real, _, _ = sets
    image = load_coco(real, allow_missing_keypoints=True).images[1]
    _, plain = real_target_of(image, FRAME)
    rgb, small = real_target_of(image, FRAME, zoom=0.7, place=(0.0, 1.0))
    assert rgb.shape == (FRAME[1], FRAME[0], 3) and (rgb[:, -1] == PAD_GREY).all()  # padded on the right
    assert np.allclose(small["boxes"][:, 2] - small["boxes"][:, 0], 0.7 * (plain["boxes"][:, 2] - plain["boxes"][:, 0]),
                       atol=1.0)
    _, big = real_target_of(image, FRAME, zoom=1.5, place=(0.0, 0.5))  # the right of the photo is cropped away
    assert len(big["boxes"]) == 1 and (big["boxes"][:, 2] <= FRAME[0]).all() and (big["boxes"] >= 0).all()
    frgb, flipped = real_target_of(image, FRAME, flip=True)
    prgb, _ = real_target_of(image, FRAME)
    assert np.array_equal(frgb, prgb[:, ::-1])
    assert np.allclose(flipped["boxes"][:, [0, 2]], FRAME[0] - plain["boxes"][:, [2, 0]])
    assert np.isclose(flipped["keypoints"][0, 0, 0], FRAME[0] - plain["keypoints"][0, 0, 0])


def test_the_mixing_ratio_is_honoured():
    """Every run prefix of k samples holds floor(k × ratio) real ones, so each batch has the share to
    within one; each source is read in epochs; ratio 0 is the rendered-only order."""
    order = BatchOrder(n_images=5, batch_size=4, seed=3, real_images=3, real_ratio=0.3)
    steps = [order.batch(s) for s in range(50)]
    real = [[i for i, _ in batch if i >= 5] for batch in steps]
    assert sum(map(len, real)) == 60 and {len(r) for r in real} == {1, 2}
    assert all(sum(len(r) for r in real[:s]) == 12 * s // 10 for s in range(51))
    seen = [i - 5 for r in real for i in r]
    assert all(sorted(seen[3 * e:3 * e + 3]) == [0, 1, 2] for e in range(20))
    rendered = [i for batch in steps for i, _ in batch if i < 5]
    assert all(sorted(rendered[5 * e:5 * e + 5]) == list(range(5)) for e in range(28))
    slots = {tuple(i >= 5 for i, _ in batch) for batch in steps}
    assert len(slots) > 2  # the real samples take different slots from step to step
    assert all(i >= 5 for s in range(5) for i, _ in BatchOrder(5, 4, 3, real_images=3, real_ratio=1.0).batch(s))
    assert [BatchOrder(5, 4, 3, real_images=3, real_ratio=0.0).batch(s) for s in range(9)] == \
        [BatchOrder(5, 4, 3).batch(s) for s in range(9)]
    whole = BatchOrder(5, 4, 3, real_images=3, real_ratio=0.3)
    shares = [BatchOrder(5, 2, 3, processes=2, rank=r, real_images=3, real_ratio=0.3) for r in (0, 1)]
    assert all(shares[0].batch(s) + shares[1].batch(s) == whole.batch(s) for s in range(9))
    with pytest.raises(ValueError, match="needs real frames"):
        BatchOrder(5, 4, 3, real_ratio=0.5)


def test_batches_are_a_function_of_seed_step_and_slot(sets):
    rendered, real, _, _ = sets
    train, photos = load_coco(rendered).images, load_coco(real, allow_missing_keypoints=True).images
    frames = RealFrames(photos, FRAME, scale_jitter=0.3)

    def batch(seed, step):
        return load_batch(train, BatchOrder(len(train), 4, seed, real_images=len(photos), real_ratio=0.5), step, frames)

    def same(a, b):
        return all(torch.equal(x, y) for x, y in zip(a[0], b[0])) and all(
            torch.equal(s[k], t[k]) for s, t in zip(a[1], b[1]) for k in s)

    first = batch(1, 5)
    assert same(first, batch(1, 5)) and not same(first, batch(2, 5)) and not same(first, batch(1, 6))
    assert sum(tuple(image.shape[1:]) == (FRAME[1], FRAME[0]) for image in first[0]) == 2  # the real half, fitted


def _losses(run):
    return [r for r in map(json.loads, (run / "log.jsonl").read_text().splitlines()) if "loss" in r]


def test_resume_with_real_frames_repeats_an_unbroken_run_and_checks_the_real_data(tmp_path, sets):
    rendered, real, split, _ = sets
    opts = TrainOptions(steps=4, real_ratio=0.5, **OPTS)
    kw = dict(real=real, real_split=(split, "train"), progress=False)
    train_detector(rendered, None, tmp_path / "a", TINY, opts, **kw)

    def stop_at_2(step):
        if step == 2:
            raise KeyboardInterrupt

    assert train_detector(rendered, None, tmp_path / "b", TINY, opts, on_step=stop_at_2, **kw)["step"] == 2
    assert train_detector(rendered, None, tmp_path / "b", TINY, opts, resume=True, **kw)["step"] == 4
    a, b = (load_detector(tmp_path / r / "model")[0].state_dict() for r in ("a", "b"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert [r["loss"] for r in _losses(tmp_path / "a")] == [r["loss"] for r in _losses(tmp_path / "b")]
    record = json.loads((tmp_path / "a" / "run.json").read_text())["real"]
    assert record["images"] == 4 and record["split"] == f"{split}:train" and record["box_only"] == 7
    # the run's identity holds the real data and its options
    with pytest.raises(ValueError, match="another real"):
        train_detector(rendered, None, tmp_path / "b", TINY, opts, resume=True, real=real, progress=False)
    with pytest.raises(ValueError, match="another real"):
        train_detector(rendered, None, tmp_path / "b", TINY, TrainOptions(steps=4, **OPTS), resume=True, progress=False)
    with pytest.raises(ValueError, match=r"options \['real_ratio'\]"):
        train_detector(rendered, None, tmp_path / "b", TINY, TrainOptions(steps=4, real_ratio=0.25, **OPTS),
                       resume=True, **kw)
    with pytest.raises(ValueError, match=r"options \['real_scale_jitter'\]"):
        train_detector(rendered, None, tmp_path / "b", TINY,
                       TrainOptions(steps=4, real_ratio=0.5, real_scale_jitter=0.0, **OPTS), resume=True, **kw)


def test_a_run_from_before_real_frames_resumes(tmp_path, sets):
    """A state.pt without the "real" record or the real options is a rendered-only run with the defaults."""
    rendered, _, _, _ = sets
    train_detector(rendered, None, tmp_path / "old", TINY, TrainOptions(steps=2, **OPTS), progress=False)
    path = tmp_path / "old" / "state.pt"
    state = torch.load(path, weights_only=False)
    del state["run"]["real"], state["run"]["options"]["real_ratio"], state["run"]["options"]["real_scale_jitter"]
    torch.save(state, path)
    assert train_detector(rendered, None, tmp_path / "old", TINY, TrainOptions(steps=3, **OPTS), resume=True,
                          progress=False)["step"] == 3


def test_box_only_real_frames_train_the_box_and_class_heads(tmp_path, sets):
    """Every sample real and box-only but one fruit (real_ratio 1, split train, one masked fruit among
    the P1 frames): the box and class losses fall, and a batch without the masked one has mask loss 0."""
    rendered, real, split, _ = sets
    run = tmp_path / "r"
    train_detector(rendered, None, run, TINY, TrainOptions(steps=12, real_ratio=1.0, real_scale_jitter=0.0,
                                                           **{**OPTS, "save_every": 12, "lr": 2e-3}),
                   real=real, real_split=(split, "train"), progress=False)
    rows = _losses(run)
    assert len(rows) == 12 and all(np.isfinite(r["loss"]) for r in rows)
    assert any(r["mask"] == 0.0 for r in rows) and any(r["mask"] > 0 for r in rows)
    assert all(r["keypoint"] >= 0 for r in rows)
    first, last = rows[:3], rows[-3:]
    mean = lambda part, k: sum(r[k] for r in part) / len(part)
    assert mean(last, "classifier") < mean(first, "classifier") and mean(last, "objectness") < mean(first, "objectness")


def test_validation_on_box_only_labels_picks_best_by_box_ap50(tmp_path, sets):
    rendered, real, split, real_val = sets
    assert val_score({"mask_ap": None, "box_ap50": 0.5, "hp_error_px_median": 5.0}) == pytest.approx(0.4)
    assert val_score({"mask_ap": 0.3, "box_ap50": 0.5, "hp_error_px_median": 5.0}) == pytest.approx(0.2)
    assert val_score({"mask_ap": None, "box_ap50": None}) is None
    result = train_detector(rendered, None, tmp_path / "v", TINY, TrainOptions(steps=3, real_ratio=0.5, **OPTS),
                            val=real_val, real=real, real_split=(split, "train"), progress=False)
    assert result["val"]["mask_ap"] is None and result["val"]["box_ap50"] is not None
    logged = [json.loads(x) for x in (tmp_path / "v" / "log.jsonl").read_text().splitlines() if '"val"' in x]
    assert logged and logged[-1]["score"] is not None
    # validating on frames the run trains on is refused
    with pytest.raises(ValueError, match="shares 2 frame"):
        train_detector(rendered, None, tmp_path / "w", TINY, TrainOptions(steps=3, real_ratio=0.5, **OPTS),
                       val=real_val, real=real, progress=False)


def test_the_cli_trains_with_real_frames_and_refuses_bad_real_options(tmp_path, sets, capsys):
    rendered, real, split, real_val = sets
    out = tmp_path / "cli"
    base = ["train-detector", "--coco", str(rendered), "--steps", "2", "--batch-size", "2", "--save-every", "2",
            "--eval-every", "2", "--eval-images", "1", "--input-size", "80x64"]
    assert main(base + ["--out", str(out), "--real", str(real), "--real-ratio", "0.5",
                        "--real-split", f"{split}:train", "--val", str(real_val)]) == 0
    text = capsys.readouterr().out
    assert "finished at step 2/2" in text and "box AP50" in text
    run = json.loads((out / "run.json").read_text())
    assert run["options"]["real_ratio"] == 0.5 and run["real"]["split"] == f"{split}:train"
    for extra, needle in ((["--real", str(real)], "--real-ratio"), (["--real-ratio", "0.5"], "need --real"),
                          (["--real", str(real), "--real-ratio", "1.5"], "real_ratio"),
                          (["--real", str(real), "--real-ratio", "0.5", "--real-split", "nosplit"], "--real-split"),
                          (["--real", str(real), "--real-ratio", "0.5", "--real-split", f"{split}:test"], "no split 'test'")):
        assert main(base + ["--out", str(tmp_path / "bad")] + extra) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and needle in err, err
