"""train-detector on a tiny set: the losses fall, a stopped run resumes exactly, and what cannot
start (an existing run, a changed recipe, shared canopies, weights that are not there) is one line."""

from __future__ import annotations

import json

import pytest
import torch

from harvest_bt.detection.checkpoints import DetectorCheckpointError, load_detector
from harvest_bt.learning.detection.train import TrainOptions, init_weights, train_detector
from harvest_bt.detection.model import build_model
from standins import cpu_fp16_precisions
from tiny_detector import TINY, write_dataset

OPTS = dict(batch_size=2, warmup=2, save_every=2, log_every=1, eval_every=3, eval_images=2, lr=1e-3)


@pytest.fixture(scope="module")
def sets(tmp_path_factory):
    root = tmp_path_factory.mktemp("sets")
    return write_dataset(root / "train", n_images=4), write_dataset(root / "val", n_images=2, seed=1, layout_seed0=900)


def _weights(folder):
    return load_detector(folder)[0].state_dict()


def test_resume_repeats_an_unbroken_run_exactly(tmp_path, sets):
    train, val = sets
    straight = train_detector(train, None, tmp_path / "a", TINY, TrainOptions(steps=4, **OPTS), val=val, progress=False)
    assert straight["step"] == 4 and not straight["interrupted"] and straight["val"] is not None
    def stop_at_2(step):
        if step == 2:
            raise KeyboardInterrupt

    stopped = train_detector(train, None, tmp_path / "b", TINY, TrainOptions(steps=4, **OPTS), val=val, progress=False,
                             on_step=stop_at_2)
    assert stopped["interrupted"] and stopped["step"] == 2
    resumed = train_detector(train, None, tmp_path / "b", TINY, TrainOptions(steps=4, **OPTS), val=val, resume=True,
                             progress=False)
    assert resumed["step"] == 4
    a, b = _weights(tmp_path / "a" / "model"), _weights(tmp_path / "b" / "model")
    assert all(torch.equal(a[k], b[k]) for k in a)
    losses = lambda run: [r["loss"] for r in map(json.loads, (tmp_path / run / "log.jsonl").read_text().splitlines()) if "loss" in r]
    assert losses("a") == losses("b")
    logged = [json.loads(x) for x in (tmp_path / "a" / "log.jsonl").read_text().splitlines()]
    assert any("val" in r for r in logged) and (tmp_path / "a" / "best" / "detector.json").exists()


def test_the_losses_fall_on_a_small_set(tmp_path, sets):
    train, _ = sets
    train_detector(train, None, tmp_path / "r", TINY,
                   TrainOptions(steps=20, **{**OPTS, "log_every": 5, "save_every": 20, "eval_every": 100}), progress=False)
    rows = [json.loads(x) for x in (tmp_path / "r" / "log.jsonl").read_text().splitlines() if "loss" in x]
    assert [r["step"] for r in rows] == [5, 10, 15, 20]
    # the RPN finds the two discs and the masks sharpen (the keypoint's 56×56-way loss takes longer)
    assert rows[-1]["objectness"] < 0.5 * rows[0]["objectness"] and rows[-1]["mask"] < rows[0]["mask"]
    assert (tmp_path / "r" / "best").is_dir()  # no validation set: best/ is the last


def test_what_cannot_start_is_one_line(tmp_path, sets):
    train, val = sets
    opts = TrainOptions(steps=2, **OPTS)
    train_detector(train, None, tmp_path / "run", TINY, opts, progress=False)
    with pytest.raises(ValueError, match="already holds a training run"):
        train_detector(train, None, tmp_path / "run", TINY, opts, progress=False)
    with pytest.raises(ValueError, match="another config"):
        train_detector(train, None, tmp_path / "run", TINY.__class__(**{**TINY.__dict__, "mask_channels": 16}), opts,
                       resume=True, progress=False)
    with pytest.raises(ValueError, match=r"options \['lr'\]"):
        train_detector(train, None, tmp_path / "run", TINY, TrainOptions(steps=2, **{**OPTS, "lr": 1e-2}), resume=True,
                       progress=False)
    with pytest.raises(ValueError, match="no training run"):
        train_detector(train, None, tmp_path / "none", TINY, opts, resume=True, progress=False)
    with pytest.raises(ValueError, match="shares 4 canopy layout seed"):
        train_detector(train, None, tmp_path / "x", TINY, opts, val=train, progress=False)
    with pytest.raises(DetectorCheckpointError, match="nothing is downloaded"):
        train_detector(train, None, tmp_path / "y", TINY, opts, init_from=tmp_path / "coco_weights.pth", progress=False)
    with pytest.raises(ValueError, match="steps must be a whole number"):
        TrainOptions(steps=0)


def test_init_from_a_checkpoint_or_a_weights_file(tmp_path, sets):
    train, _ = sets
    train_detector(train, None, tmp_path / "base", TINY, TrainOptions(steps=2, **OPTS), progress=False)
    model = build_model(TINY)
    note = init_weights(model, tmp_path / "base")
    assert note["tensors_loaded"] == note["tensors_total"]
    source = load_detector(tmp_path / "base")[0].state_dict()
    assert all(torch.equal(model.state_dict()[k], source[k]) for k in source)
    # a torchvision-style weights file: only the tensors that fit are taken
    partial = {k: v for k, v in source.items() if k.startswith("backbone.")}
    torch.save({"model": partial}, tmp_path / "weights.pth")
    note = init_weights(build_model(TINY), tmp_path / "weights.pth")
    assert 0 < note["tensors_loaded"] == len(partial) < note["tensors_total"]
    (tmp_path / "junk.pth").write_bytes(b"not a torch file")
    with pytest.raises(DetectorCheckpointError, match="cannot be read"):
        init_weights(build_model(TINY), tmp_path / "junk.pth")
    # fine-tuning starts a new run from the weights
    run = train_detector(train, None, tmp_path / "ft", TINY, TrainOptions(steps=2, **OPTS), init_from=tmp_path / "base",
                         progress=False)
    assert run["step"] == 2
    assert json.loads((tmp_path / "ft" / "log.jsonl").read_text().splitlines()[0])["event"] == "init"
    # a resumed fine-tune still says what it started from
    train_detector(train, None, tmp_path / "ft", TINY, TrainOptions(steps=3, **OPTS), resume=True, progress=False)
    assert json.loads((tmp_path / "ft" / "model" / "detector.json").read_text())["training"]["init_from"] == str(tmp_path / "base")


def test_torchvision_coco_weights_fit_the_papers_model(tmp_path):
    """What a user with torchvision's COCO Mask R-CNN weights on disk gets: everything but the
    91-class predictors (a state dict of torchvision's own model stands in for the file)."""
    from torchvision.models.detection import maskrcnn_resnet50_fpn

    from harvest_bt.detection.model import config_for

    torch.save(maskrcnn_resnet50_fpn(weights=None, weights_backbone=None).state_dict(), tmp_path / "coco.pth")
    model = build_model(config_for("resnet50_fpn"))
    note = init_weights(model, tmp_path / "coco.pth")
    own = model.state_dict()
    backbone = [k for k in own if k.startswith("backbone.")]
    assert note["tensors_loaded"] >= len(backbone) + 10
    assert note["tensors_loaded"] < note["tensors_total"]  # the keypoint branch and the 2-class predictors stay


def test_the_fp16_scaler_is_saved_and_restored(tmp_path, sets, monkeypatch):
    """A resumed fp16 run continues from the saved loss scale, not the default: the scaler's state is
    in state.pt (here a CPU GradScaler stands in, since fp16 training itself needs CUDA)."""
    from harvest_bt.learning.detection import train as detector_train
    made = cpu_fp16_precisions(monkeypatch, detector_train)
    train, _ = sets
    train_detector(train, None, tmp_path / "run", TINY, TrainOptions(steps=2, **OPTS), progress=False)
    state_path = tmp_path / "run" / "state.pt"
    state = torch.load(state_path, weights_only=False)
    assert state["scaler"]["scale"] == made[0].scaler.get_scale() and state["scaler"]["_growth_tracker"] == 2
    state["scaler"].update(scale=1024.0, _growth_tracker=7)
    torch.save(state, state_path)
    train_detector(train, None, tmp_path / "run", TINY, TrainOptions(steps=3, **OPTS), resume=True, progress=False)
    resumed = made[1].state_dict()
    assert resumed["_growth_tracker"] == 8 and resumed["scale"] == 1024.0  # one more step from the saved state


def test_precision_state_round_trip(tmp_path):
    from harvest_bt.learning.training.precision import SCALER_FILE, Precision

    assert Precision("off", "cpu").state_dict() is None and not Precision("off", "cpu").load(tmp_path)
    fp16 = Precision("fp16", "cpu")
    fp16.scaler.scale(torch.ones(()))  # the scale exists once a loss was scaled
    fp16.scaler.update(new_scale=512.0)
    fp16.save(tmp_path)
    assert (tmp_path / SCALER_FILE).is_file()
    again = Precision("fp16", "cpu")
    assert again.load(tmp_path) and again.scaler.get_scale() == 512.0
    assert not Precision("bf16", "cpu").load(tmp_path)  # bf16 has no scaler: the saved state is not needed
