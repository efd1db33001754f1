"""Hand-made detector data and a CPU-tiny detector for the detection tests (tests/ is on sys.path).

:func:`write_dataset` draws orange discs on a green background with known masks, harvest points
(visible, hidden and outside the image) and a depth image, and writes them as a COCO file the way
render-frames does. :data:`TINY` is a Mask R-CNN small enough for a forward/backward pass in well
under a second.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from harvest_bt.detection.model import DetectorConfig
from harvest_bt.learning.detection.coco import coco_annotation, write_coco

TINY = DetectorConfig(min_size=64, max_size=80, mask_channels=8, keypoint_layers=1, keypoint_channels=8,
                      box_representation=32, proposals=20, rois_per_image=16, detections_per_image=5,
                      anchor_sizes=(8, 16, 32, 64, 128))
H, W = 60, 80
K = {"fx": 60.0, "fy": 60.0, "cx": 40.0, "cy": 30.0}


def disc(centre: tuple[float, float], radius: float, shape=(H, W)) -> np.ndarray:
    vs, us = np.mgrid[0:shape[0], 0:shape[1]]
    return (us - centre[0]) ** 2 + (vs - centre[1]) ** 2 <= radius ** 2


def write_dataset(root: Path, n_images: int = 4, seed: int = 0, layout_seed0: int = 100) -> Path:
    """``n_images`` frames with two fruits each: one whose harvest point is visible (2), one with it
    labelled but hidden (1) or, every third image, outside the image (0). Depth 0.5 m on the fruits,
    0.9 m elsewhere (mm PNG). Returns the COCO file."""
    rng = np.random.default_rng(seed)
    (root / "images").mkdir(parents=True, exist_ok=True)
    (root / "depth").mkdir(exist_ok=True)
    images, annotations = [], []
    for i in range(n_images):
        rgb = np.zeros((H, W, 3), np.uint8)
        rgb[:] = (40, 120, 40)
        depth = np.full((H, W), 900, np.uint16)
        fruits = [((20 + rng.uniform(-3, 3), 22 + rng.uniform(-3, 3)), 9.0),
                  ((55 + rng.uniform(-3, 3), 35 + rng.uniform(-3, 3)), 11.0)]
        anns = []
        for j, (c, r) in enumerate(fruits):
            m = disc(c, r)
            rgb[m] = (230, 120, 20)
            depth[m] = 500
            if j == 0:
                kp = (c[0], c[1] + 0.5 * r, 2)
            elif i % 3 == 2:
                kp = (0.0, 0.0, 0)
            else:
                kp = (c[0] + 0.9 * r, c[1] + 0.9 * r, 1)
            z = 0.5
            p_c = [(kp[0] - K["cx"]) * z / K["fx"], (kp[1] - K["cy"]) * z / K["fy"], z]
            anns.append(coco_annotation(0, 0, m, kp, occlusion=0.1 + 0.6 * j, harvest_point_camera=p_c, fruit_id=j))
        name = f"f{i:03d}"
        cv2.imwrite(str(root / "images" / f"{name}.png"), rgb[..., ::-1])
        cv2.imwrite(str(root / "depth" / f"{name}.png"), depth)
        image_id = i + 1
        images.append({"id": image_id, "file_name": f"images/{name}.png", "width": W, "height": H,
                       "depth_file": f"depth/{name}.png", "depth_scale": 0.001, "intrinsics": K,
                       "camera_pose": np.eye(4).tolist(), "layout_seed": layout_seed0 + i, "canopy": i,
                       "source": "test"})
        for a in anns:
            annotations.append({**a, "id": len(annotations) + 1, "image_id": image_id})
    path = root / "coco.json"
    write_coco(path, images, annotations, {"description": "tiny test set"})
    return path


def read(path: Path) -> dict:
    return json.loads(Path(path).read_text())
