"""Time the learned detector per 640×480 frame on the CPU (eq. 4: masks, harvest points, scores).

The timed call is the Detector driver's ``detect`` (network, mask threshold, conversion to
detections) on real test frames (a render-frames COCO set), with torch on ``--threads`` threads
(this machine has 2). The figure is the median (and p90) over the frames after a warm-up, with the
mean number of detections, since the heads' cost grows with it. ``--unprepared`` also times the
same checkpoint as it loads, without :func:`~harvest_bt.detection.inference.for_inference` (its
BatchNorm folding and channels-last layout), the two taking turns frame by frame so that a change
in the machine's load hits both. ``--paper`` also times the paper's ResNet-50-FPN configuration
(untrained, readied the same way, its box threshold set so it returns as many instances as the
shipped model found) at the same frames. Goal: ≤ 150 ms per frame for the shipped backbone.

    python benchmarks/bench_detector.py --coco DIR/coco.json [--checkpoint shipped:hp-detector] [--frames 60] [--unprepared] [--paper]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable


def _time(detects: dict[str, Callable], frames) -> dict[str, tuple[float, float, float]]:
    """name → (median ms, p90 ms, mean detections), every detect run on each frame in turn."""
    for detect in detects.values():
        detect(frames[0])
    times = {name: [] for name in detects}
    counts = {name: [] for name in detects}
    for frame in frames:
        for name, detect in detects.items():
            t = time.perf_counter()
            counts[name].append(len(detect(frame)))
            times[name].append(time.perf_counter() - t)
    result = {}
    for name, ts in times.items():
        ts.sort()
        result[name] = (1000 * statistics.median(ts), 1000 * ts[int(0.9 * (len(ts) - 1))], statistics.mean(counts[name]))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--coco", required=True, help="a render-frames COCO file (the test split)")
    parser.add_argument("--checkpoint", default="shipped:hp-detector")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--unprepared", action="store_true",
                        help="also time the checkpoint as loaded, without for_inference's folding and layout")
    parser.add_argument("--paper", action="store_true", help="also time the paper's ResNet-50-FPN configuration")
    args = parser.parse_args()

    import numpy as np
    import torch

    from harvest_bt.detection.checkpoints import load_detector
    from harvest_bt.detection.inference import for_inference, predict
    from harvest_bt.detection.model import DetectorConfig, build_model
    from harvest_bt.drivers.learned_detector import LearnedDetector
    from harvest_bt.learning.detection.coco import load_coco
    from harvest_bt.learning.detection.data import read_rgb
    from harvest_bt.types import RGBDFrame

    torch.set_num_threads(args.threads)
    data = load_coco(args.coco)
    images = data.images[: args.frames]
    frames = [RGBDFrame(rgb=read_rgb(im), depth=np.zeros((im.height, im.width), np.float32), K=np.eye(3)) for im in images]
    detector = LearnedDetector(args.checkpoint, device="cpu")
    shape = f"{frames[0].rgb.shape[1]}×{frames[0].rgb.shape[0]}"
    detects = {"driver": detector.detect}
    if args.unprepared:
        plain = load_detector(args.checkpoint)[0]
        detects["unprepared"] = lambda f: predict(plain, f.rgb, detector.mask_threshold, detector.min_pixels)
    timed = _time(detects, frames)
    median, p90, count = timed["driver"]
    print(f"{detector.config.backbone} ({args.checkpoint}): {median:.0f} ms median, {p90:.0f} ms p90 per "
          f"{shape} frame, {count:.1f} detections, {args.threads} threads, {len(frames)} frames")
    if args.unprepared:
        median, p90, count = timed["unprepared"]
        print(f"  the same, unprepared (as loaded): {median:.0f} ms median, {p90:.0f} ms p90, {count:.1f} detections")
    if args.paper:
        model = build_model(DetectorConfig.paper())
        model.roi_heads.detections_per_img = max(1, round(timed["driver"][2]))
        model.roi_heads.score_thresh = 0.0
        for_inference(model)
        median, p90, n = _time({"paper": lambda f: predict(model, f.rgb)}, frames)["paper"]
        print(f"resnet50_fpn (paper's configuration, untrained, {n:.1f} detections): {median:.0f} ms median, "
              f"{p90:.0f} ms p90")


if __name__ == "__main__":
    main()
