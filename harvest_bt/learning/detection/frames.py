"""``render-frames``: annotated wrist-camera frames of the simulated canopy as a COCO dataset
(docs/design.md §12).

Each *canopy* ``i`` of a dataset seeded ``seed`` is a layout generated from
:func:`canopy_seed` ``(seed, i)`` with the demonstrations' mix of canopies (sparse to dense, some
clustered: :func:`~harvest_bt.drivers.sim.canopies.mixed_canopy_params`), a randomised look
(:mod:`harvest_bt.drivers.sim.appearance`; a share of canopies keep the default look the deployed
sim has) and ``frames_per_canopy`` views of it, from where the deployed camera looks:

- ``home``: the scan pose, where every episode starts and every attempt is scheduled from;
- ``approach``: the hand placed (inverse kinematics, no physics) on the way to one fruit — on its
  approach line at a stand-off of up to 40 cm with a sideways/vertical offset and a tilt, and a
  share of close-ups (stand-off under 6 cm: one fruit fills the frame; offsets push others across the
  image border);
- ``demonstrator`` / ``policy``: frames taken during a run of the harvest tree on the canopy, driven
  by the scripted demonstrator or by the shipped policy (``--policy``): the views real attempts pass
  through, leaves pushed aside by the hand included.

**Domain randomisation** (on by default, ``randomise=False`` / ``--no-randomise`` for the frames
as they were before it): the canopies that do not keep the default look get render-frames' scene
randomisation instead of the sim's own look randomisation (:mod:`harvest_bt.drivers.sim.randomisation`:
textures and colours of leaves, bark, ground and fruit, sun, shadows, sky, render-only scenery and
unlabelled hard negatives), and each of their frames the image part (a real background photo from
``backgrounds`` behind the far background, photometric transforms by albumentations), seeded by
(seed, frame index); the runs of the tree on such canopies see the fruit through the sim's ground-truth
detector (the shipped one never saw these looks). Every range is in :class:`~harvest_bt.drivers.sim.randomisation.RandomisationRanges`,
recorded whole in ``render_config.json`` and the COCO file's ``info.settings``; each image records
what was drawn for it. Labels are the render's: photometric transforms change pixels only.

Annotations come from the sim's ground truth (:func:`~harvest_bt.drivers.sim.groundtruth.ground_truth`):
every fruit with at least ``min_pixels`` visible pixels (on the tree, in the hand, in the bin), its visible mask, the annotated
harvest point and its COCO visibility, and φ (eq. 7). The sensor depth (noise and holes, as the
detector pipeline gets it) is stored as 16-bit PNG in mm.

The work is resumable: each finished canopy is appended to ``frames.partial.jsonl``; a call on the
same directory with the same settings skips the canopies there, and the COCO file is assembled
when the last one is done. Same seed and settings, same dataset; a later call with more
``frames`` extends it (canopy i is the same in a dataset of any size), one with fewer cuts it.
The COCO file's ``info.fruit_size_px`` (and the summary) give the distribution of √(visible mask
area) in pixels, to compare with real photos' fruit at working distance.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harvest_bt.method.approach import approach_axis, approach_frame, grasp_orientation
from harvest_bt.session import Session

from .coco import DEPTH_SCALE, coco_annotation, write_coco
from .labels.images import list_images

if TYPE_CHECKING:
    from harvest_bt.drivers.sim.image_randomiser import ImageRandomiser
    from harvest_bt.drivers.sim.randomisation import RandomisationRanges

COCO_FILE = "coco.json"
PARTIAL_FILE = "frames.partial.jsonl"
CONFIG_FILE = "render_config.json"
#: salt of the canopy seeds, apart from the demonstrations' and the evaluation variants'
_CANOPY_SALT = 0xF4A3E


@dataclass(frozen=True)
class FrameOptions:
    """How the views are drawn (see the module doc). ``episode_share``: canopies whose views come
    from a run of the tree; ``policy_share``: of those, the ones the shipped policy drives;
    ``default_look_share``: canopies with the default look; ``close_share``: approach views that are
    close-ups; ``episode_stride``: control steps between candidate frames of a run (one is kept at
    random among every ``frames_per_canopy`` spread over the run); ``episode_attempts``: attempts
    per run; ``min_pixels``: visible pixels for a fruit to be annotated."""

    frames_per_canopy: int = 6
    episode_share: float = 0.35
    policy_share: float = 0.4
    default_look_share: float = 0.2
    close_share: float = 0.3
    max_standoff: float = 0.40
    episode_stride: int = 8
    episode_attempts: int = 2
    min_pixels: int = 30
    policy: str = "shipped:hp-act"


def canopy_seed(seed: int, index: int) -> int:
    """The layout seed of canopy ``index`` of a dataset seeded ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index), _CANOPY_SALT]).generate_state(1, dtype=np.uint32)[0])


@dataclass
class _View:
    render: Any            # RenderOutput
    truths: list           # FruitTruth
    source: str


def render_frames(out_dir: str | Path, frames: int, seed: int = 0, options: FrameOptions | None = None,
                  profile: str = "sim", progress: bool = True, overwrite: bool = False, randomise: bool = True,
                  ranges: RandomisationRanges | None = None, backgrounds: str | Path | None = None) -> dict[str, Any]:
    """Render ``frames`` annotated frames into ``out_dir`` (resuming what is there); returns a summary.

    ``randomise``: the domain randomisation (module doc) with ``ranges`` (a
    :class:`~harvest_bt.drivers.sim.randomisation.RandomisationRanges`, default its defaults) and the
    photos of the ``backgrounds`` folder (searched recursively) behind the far background; off, the
    frames are those rendered before it existed."""
    opts = options or FrameOptions()
    out = Path(out_dir)
    if frames < 1:
        raise ValueError(f"--frames must be ≥ 1, got {frames}")
    settings: dict[str, Any] = {"seed": int(seed), "profile": profile, "options": asdict(opts)}
    randomiser = None
    if randomise:
        from harvest_bt.drivers.sim.image_randomiser import ImageRandomiser
        from harvest_bt.drivers.sim.randomisation import RandomisationRanges

        ranges = ranges or RandomisationRanges()
        photos = _background_photos(backgrounds)
        settings["randomisation"] = {"ranges": ranges.as_dict(), "backgrounds": None if backgrounds is None else {
            "folder": str(Path(backgrounds).resolve()), "files": [p.relative_to(backgrounds).as_posix() for p in photos]}}
        randomiser = ImageRandomiser(ranges, photos)
    elif backgrounds is not None or ranges is not None:
        raise ValueError("--backgrounds and randomisation ranges need the randomisation (drop --no-randomise)")
    _prepare(out, settings, overwrite)
    done = _read_partial(out)
    n_canopies = math.ceil(frames / opts.frames_per_canopy)

    def wanted(index: int) -> int:
        return min(opts.frames_per_canopy, frames - index * opts.frames_per_canopy)

    # a canopy rendered with another number of views (the last one of a smaller call) is rendered again
    done = {i: record for i, record in done.items() if i < n_canopies and len(record["images"]) == wanted(i)}
    session = Session.create("harvest", profile, params={"max_attempts": opts.episode_attempts})
    policy = None
    have = sum(len(c["images"]) for c in done.values())
    start = time.perf_counter()
    bar = _progress(frames, have, progress)
    try:
        with (out / PARTIAL_FILE).open("a", encoding="utf-8") as log:
            for index in range(n_canopies):
                if index in done:
                    continue
                plan = _canopy_plan(seed, index, opts)
                if plan["source"] == "policy" and policy is None:
                    policy = session.make_policy({"type": "act", "checkpoint": opts.policy}, 0)
                record = _render_canopy(out, session, index, plan, wanted(index), opts, policy, randomiser)
                log.write(json.dumps(record) + "\n")
                log.flush()
                done[index] = record
                bar.update(len(record["images"]))
    finally:
        bar.close()
    sizes = fruit_sizes(done)
    _assemble(out, done, {**settings, "frames": int(frames)}, sizes)
    return {"out": str(out), "frames": sum(len(c["images"]) for c in done.values()), "complete": True,
            "annotations": sum(len(a) for c in done.values() for a in c["annotations"]), "wall_s": time.perf_counter() - start,
            "fruit_size_px": sizes}


def _background_photos(folder: str | Path | None) -> list[Path]:
    """The photos of a ``--backgrounds`` folder (recursively, in name order); one-line errors."""
    if folder is None:
        return []
    path = Path(folder)
    if not path.is_dir():
        raise ValueError(f"--backgrounds {folder}: not a folder")
    photos = list_images(path)
    if not photos:
        raise ValueError(f"--backgrounds {folder}: no images in it")
    return photos


def fruit_sizes(done: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """The distribution of √(visible mask area) in px over the annotated fruits of ``done`` (the
    frames' width with it, to compare with real photos): count, mean, percentiles 5, 25, 50, 75, 95."""
    sizes = np.sqrt([float(ann["area"]) for record in done.values() for anns in record["annotations"] for ann in anns])
    widths = sorted({int(image["width"]) for record in done.values() for image in record["images"]})
    out: dict[str, Any] = {"n": int(sizes.size), "image_width": widths}
    if sizes.size:
        p5, p25, p50, p75, p95 = np.percentile(sizes, [5, 25, 50, 75, 95])
        out.update(mean=round(float(sizes.mean()), 1), p5=round(float(p5), 1), p25=round(float(p25), 1),
                   median=round(float(p50), 1), p75=round(float(p75), 1), p95=round(float(p95), 1))
    return out


def _progress(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="frame", desc="render-frames", disable=not enabled,
                dynamic_ncols=True)


def _prepare(out: Path, settings: dict[str, Any], overwrite: bool) -> None:
    """Create ``out``; refuse (one line) to mix settings with what is there unless ``overwrite``
    (the frame count is not a setting: canopy i is the same in a dataset of any size)."""
    config = out / CONFIG_FILE
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a directory")
    if config.exists():
        previous = json.loads(config.read_text())
        if previous != settings:
            if not overwrite:
                changed = sorted(k for k in set(previous) | set(settings) if previous.get(k) != settings.get(k))
                raise ValueError(f"{out} holds frames rendered with other settings ({', '.join(changed)} differ); "
                                 "use another --out, or --overwrite to start it again")
            for name in (COCO_FILE, PARTIAL_FILE):
                (out / name).unlink(missing_ok=True)
    elif (out / COCO_FILE).exists() or (out / PARTIAL_FILE).exists():
        raise ValueError(f"{out} holds a dataset without its {CONFIG_FILE}; use another --out")
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "depth").mkdir(exist_ok=True)
    config.write_text(json.dumps(settings, indent=2))


def _read_partial(out: Path) -> dict[int, dict[str, Any]]:
    """The canopies already finished: those of an assembled COCO file, then those of the partial log
    (a torn last line, from a kill mid-write, is dropped)."""
    done: dict[int, dict[str, Any]] = {}
    coco = out / COCO_FILE
    if coco.exists():
        data = json.loads(coco.read_text(encoding="utf-8"))
        by_image: dict[int, list] = {}
        for ann in data["annotations"]:
            by_image.setdefault(ann["image_id"], []).append({k: v for k, v in ann.items() if k not in ("id", "image_id")})
        for image in data["images"]:
            record = done.setdefault(int(image["canopy"]), {"canopy": int(image["canopy"]), "images": [], "annotations": []})
            record["images"].append({k: v for k, v in image.items() if k != "id"})
            record["annotations"].append(by_image.get(image["id"], []))
    path = out / PARTIAL_FILE
    if not path.exists():
        return done
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        done[int(record["canopy"])] = record
    return done


def _canopy_plan(seed: int, index: int, opts: FrameOptions) -> dict[str, Any]:
    """Layout seed, look and view source of canopy ``index`` (a function of (seed, index) only)."""
    from harvest_bt.drivers.sim.canopies import mixed_canopy_params

    layout_seed = canopy_seed(seed, index)
    rng = np.random.default_rng([layout_seed, 0x51E])
    episode = rng.random() < opts.episode_share
    source = ("policy" if rng.random() < opts.policy_share else "demonstrator") if episode else "approach"
    look = None if rng.random() < opts.default_look_share else {"seed": int(rng.integers(2**31))}
    return {"layout_seed": layout_seed, "layout_params": mixed_canopy_params(layout_seed), "source": source,
            "appearance": look, "view_seed": int(rng.integers(2**31))}


def _render_canopy(out: Path, session: Session, index: int, plan: dict[str, Any], wanted: int,
                   opts: FrameOptions, policy, randomiser: ImageRandomiser | None = None) -> dict[str, Any]:
    """Render one canopy's views, write their files, and return its record for the partial log.
    With ``randomiser`` (an :class:`~harvest_bt.drivers.sim.image_randomiser.ImageRandomiser`), a canopy
    drawn to be randomised gets the scene randomisation and its frames the image part."""
    config = {"layout": None, "layout_params": plan["layout_params"], "appearance": plan["appearance"],
              "lost_frame_rate": 0.0}
    randomised = randomiser is not None and plan["appearance"] is not None
    if randomised:
        config["appearance"] = None
        config["randomisation"] = {"seed": plan["appearance"]["seed"], "ranges": randomiser.ranges.as_dict()}
        # the run's detector is the sim's ground truth: the shipped one never saw these looks, and a
        # run in which it sees no fruit makes no attempt, nor the views of one
        config["detector"] = {"type": "ground_truth"}
    if plan["source"] == "demonstrator":
        config["policy"] = {"type": "demonstrator"}
    canopy_session = session.with_config(config)
    rng = np.random.default_rng(plan["view_seed"])
    with canopy_session.drivers(seed=plan["layout_seed"], policy=policy if plan["source"] == "policy" else None) as drivers:
        world, renderer = drivers.extras["world"], drivers.extras["renderer"]
        scene_record = world.dressing.record if randomised else None
        views = [_view(world, renderer, "home", opts)]
        if plan["source"] == "approach":
            views += _approach_views(world, renderer, drivers.motion.kinematics, wanted - 1, rng, opts)
        else:
            views += _episode_views(canopy_session, drivers, world, renderer, wanted - 1, rng, opts, plan["source"])
    images, annotations = [], []
    for j, view in enumerate(views[:wanted]):
        name = f"c{index:05d}_{j:02d}"
        rendered = view.render
        rgb, drawn = rendered.rgb, None
        if randomised:
            from harvest_bt.drivers.sim.image_randomiser import frame_seed

            rgb, image_record = randomiser(rendered.rgb, rendered.depth_raw, frame_seed(plan["layout_seed"], j))
            drawn = {"scene": scene_record, "image": image_record}
        _write_view(out, name, rgb, rendered.depth)
        K, T_BC = rendered.K, rendered.T_BC
        images.append({"file_name": f"images/{name}.png", "width": int(rendered.rgb.shape[1]),
                       "height": int(rendered.rgb.shape[0]), "depth_file": f"depth/{name}.png",
                       "depth_scale": DEPTH_SCALE,
                       "intrinsics": {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2])},
                       "camera_pose": np.round(T_BC, 6).tolist(), "layout_seed": plan["layout_seed"],
                       "canopy": index, "source": view.source, "look": "default" if plan["appearance"] is None else "randomised"})
        if drawn is not None:
            images[-1]["randomisation"] = drawn
        anns = []
        for truth in view.truths:
            anns.append(_annotation(truth, rendered))
        annotations.append(anns)
    return {"canopy": index, "images": images, "annotations": annotations}


def _annotation(truth, rendered) -> dict[str, Any]:
    """The COCO fields of one fruit (ids are given when the file is assembled)."""
    h, w = rendered.segmentation.shape
    u, v = (float(x) for x in truth.harvest_point_px)
    inside = math.isfinite(u) and math.isfinite(v) and -0.5 <= u < w - 0.5 and -0.5 <= v < h - 0.5
    vis = 2 if truth.harvest_point_visible else (1 if inside else 0)
    R, t = rendered.T_BC[:3, :3], rendered.T_BC[:3, 3]
    p_c = (np.asarray(truth.harvest_point_B) - t) @ R
    return coco_annotation(0, 0, truth.visible_mask, (u, v, vis), occlusion=round(float(truth.phi), 4),
                           harvest_point_camera=[round(float(x), 5) for x in p_c], fruit_id=int(truth.fruit_id))


def _view(world, renderer, source: str, opts: FrameOptions) -> _View:
    rendered = renderer.render()
    return _View(rendered, _truths(world, rendered, opts), source)


def _truths(world, rendered, opts: FrameOptions) -> list:
    """Every fruit in view with ``min_pixels`` visible, on the tree or not (one in the hand, in the
    bin or on the ground is still a fruit to the camera)."""
    from harvest_bt.drivers.sim.groundtruth import ground_truth

    return ground_truth(world, rendered, min_pixels=opts.min_pixels, include_detached=True)


def _approach_views(world, renderer, kinematics, n: int, rng: np.random.Generator, opts: FrameOptions) -> list[_View]:
    """Views with the hand placed on the way to a fruit (module doc); poses the arm cannot reach
    are drawn again (up to 4n draws)."""
    from scipy.spatial.transform import Rotation

    from harvest_bt.drivers.sim.groundtruth import annotated_harvest_point

    views: list[_View] = []
    home = world.arm_q()
    for _ in range(4 * max(n, 0)):
        if len(views) >= n:
            break
        fid = int(rng.choice(world.fruit_ids))
        hp = annotated_harvest_point(world.fruit_centre(fid), world.fruit_radius(fid), world.fruit_stem_anchor(fid),
                                     body=world.fruit_body_axes(fid))
        close = rng.random() < opts.close_share
        standoff = rng.uniform(-0.01, 0.06) if close else rng.uniform(0.06, opts.max_standoff)
        frame = approach_frame(hp)
        spread = 0.015 + 0.2 * max(standoff, 0.0)
        position = hp - frame[0] * standoff + frame[1] * rng.uniform(-spread, spread) + frame[2] * rng.uniform(-spread, spread)
        tilt = Rotation.from_rotvec(rng.normal(0.0, math.radians(7.0), 3)).as_matrix()
        T = np.eye(4)
        T[:3, :3] = grasp_orientation(approach_axis(hp)) @ tilt
        T[:3, 3] = position
        result = kinematics.ik(T, home, max_iter=150)
        if not result.success:
            continue
        world.set_arm_q(result.q)
        views.append(_view(world, renderer, "approach", opts))
    world.set_arm_q(home)
    return views


def _episode_views(session: Session, drivers, world, renderer, n: int, rng: np.random.Generator,
                   opts: FrameOptions, source: str) -> list[_View]:
    """Views taken during a run of the tree on the canopy: every ``episode_stride`` control steps a
    candidate, and ``n`` of them kept, spread over the run."""
    candidates: list[_View] = []
    phase = int(rng.integers(opts.episode_stride))
    steps = [0]

    def observe() -> None:
        steps[0] += 1
        if (steps[0] + phase) % opts.episode_stride == 0:
            rendered = renderer.render()
            candidates.append(_View(rendered, _truths(world, rendered, opts), source))

    drivers.motion.step_observers.append(observe)
    session.run(drivers, max_ticks=20_000)
    if len(candidates) <= n:
        return candidates
    # one at random from each of n equal stretches of the run
    edges = np.linspace(0, len(candidates), n + 1)
    return [candidates[int(rng.integers(int(a), max(int(a) + 1, int(b))))] for a, b in zip(edges[:-1], edges[1:])]


def _write_view(out: Path, name: str, rgb: np.ndarray, depth: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(out / "images" / f"{name}.png"), np.ascontiguousarray(rgb[..., ::-1])):
        raise OSError(f"could not write {out / 'images' / name}.png")
    depth_mm = np.clip(np.round(depth / DEPTH_SCALE), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(out / "depth" / f"{name}.png"), depth_mm):
        raise OSError(f"could not write {out / 'depth' / name}.png")


def _assemble(out: Path, done: dict[int, dict[str, Any]], settings: dict[str, Any], sizes: dict[str, Any]) -> None:
    """Number the images and annotations in canopy order, write the COCO file, drop the partial log."""
    images, annotations = [], []
    for index in sorted(done):
        record = done[index]
        for image, anns in zip(record["images"], record["annotations"]):
            image_id = len(images) + 1
            images.append({"id": image_id, **image})
            for ann in anns:
                annotations.append({**ann, "id": len(annotations) + 1, "image_id": image_id})
    seeds = sorted({im["layout_seed"] for im in images})
    info = {"description": "harvest-bt render-frames: simulated canopy, wrist camera", "version": "1",
            "settings": settings, "layout_seeds": seeds, "fruit_size_px": sizes}
    write_coco(out / COCO_FILE, images, annotations, info)
    (out / PARTIAL_FILE).unlink(missing_ok=True)
