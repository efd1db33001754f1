"""Time the learned detector per 640×480 frame on the CPU (eq. 4: masks, harvest points, scores).

The timed call is the Detector driver's ``detect`` (network, mask threshold, conversion to
detections) on real test frames (a render-frames COCO set), with torch on ``--threads`` threads
(this machine has 2). The figure is the median (and p90) over the frames after a warm-up, with the
mean number of detections, since the heads' cost grows with it. ``--paper`` also times the paper's
ResNet-50-FPN configuration (untrained, its box threshold set so it returns as many instances as the
shipped model found) at the same frames. Goal: ≤ 150 ms per frame for the shipped backbone.

    python benchmarks/bench_detector.py --coco DIR/coco.json [--checkpoint shipped:hp-detector] [--frames 60] [--paper]
"""

from __future__ import annotations

import argparse
import statistics
import time


def _time(detect, frames) -> tuple[float, float, float]:
    detect(frames[0])
    times, counts = [], []
    for frame in frames:
        t = time.perf_counter()
        counts.append(len(detect(frame)))
        times.append(time.perf_counter() - t)
    times.sort()
    return 1000 * statistics.median(times), 1000 * times[int(0.9 * (len(times) - 1))], statistics.mean(counts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--coco", required=True, help="a render-frames COCO file (the test split)")
    parser.add_argument("--checkpoint", default="shipped:hp-detector")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--paper", action="store_true", help="also time the paper's ResNet-50-FPN configuration")
    args = parser.parse_args()

    import numpy as np
    import torch

    from harvest_bt.detection.inference import predict
    from harvest_bt.detection.model import DetectorConfig, build_model
    from harvest_bt.drivers.learned_detector import LearnedDetector
    from harvest_bt.learning.detection.coco import load_coco
    from harvest_bt.learning.detection.data import read_rgb
    from harvest_bt.types import RGBDFrame

    torch.set_num_threads(args.threads)
    data = load_coco(args.coco)
    images = data.images[: args.frames]
    frames = [RGBDFrame(rgb=read_rgb(im), depth=np.zeros((im.height, im.width), np.float32), K=np.eye(3)) for im in images]
    detector = LearnedDetector(args.checkpoint)
    median, p90, count = _time(detector.detect, frames)
    print(f"{detector.config.backbone} ({args.checkpoint}): {median:.0f} ms median, {p90:.0f} ms p90 per "
          f"{frames[0].rgb.shape[1]}×{frames[0].rgb.shape[0]} frame, {count:.1f} detections, {args.threads} threads, "
          f"{len(frames)} frames")
    if args.paper:
        model = build_model(DetectorConfig.paper()).eval()
        model.roi_heads.detections_per_img = max(1, round(count))
        model.roi_heads.score_thresh = 0.0
        median, p90, n = _time(lambda f: predict(model, f.rgb), frames)
        print(f"resnet50_fpn (paper's configuration, untrained, {n:.1f} detections): {median:.0f} ms median, "
              f"{p90:.0f} ms p90")


if __name__ == "__main__":
    main()
