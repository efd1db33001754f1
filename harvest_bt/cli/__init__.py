"""The `harvest-bt` command line: list, validate, show, run and export named trees; collect demonstrations.

Bad input ends with one line per problem on stderr and exit code 2, never a traceback; a fault
while a tree runs ends with the arm stopped, the dumps written and exit code 1.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path
from typing import Any

import yaml

from harvest_bt.interrupts import exit_status, signal_name, signal_number, sigterm_as_interrupt

from .common import EXIT_FAULT, EXIT_USAGE, UsageError, add_device_options
from .convert import add_convert_command
from .detector import add_detector_commands
from .labels import add_label_commands
from .policy import add_policy_commands
from .self_train import add_self_train_command


def _library(extra: list[str] | None):
    from harvest_bt.tree.loader import TreeLibrary, default_tree_paths

    return TreeLibrary.load(default_tree_paths() + [Path(p) for p in (extra or [])])


def _parse_sets(items: list[str], option: str = "--set") -> dict[str, Any]:
    """``--set name=value`` pairs; values are parsed as YAML scalars (5, 0.3, true, text)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"{option} expects name=value, got '{item}'")
        try:
            out[name] = yaml.safe_load(value)
        except yaml.YAMLError as err:
            problem = getattr(err, "problem", None) or str(err).splitlines()[0]
            raise UsageError(f"{option} {item!r}: the value is not valid YAML ({problem})") from err
    return out


def cmd_list(args: argparse.Namespace) -> int:
    from harvest_bt.tree.plugins import default_registry
    from harvest_bt.tree.registry import NodeKind

    library = _library(args.trees)
    print("Trees:")
    for name in library.names():
        print(f"  {name:28s} {library.file_of(name)}")
        if library.description(name):
            print(f"  {'':28s} {library.description(name)}")
    registry = default_registry()
    for kind, title in ((NodeKind.COMPOSITE, "Composites"), (NodeKind.DECORATOR, "Decorators"), (NodeKind.LEAF, "Leaves")):
        print(f"\n{title}:")
        for spec in (s for s in registry.specs() if s.kind == kind):
            print(f"  {spec.name:20s} {spec.doc}")
            for pname, info in spec.params_spec.items():
                print(f"  {'':20s}   {pname}: {_describe_param(info)}")
    return 0


def _describe_param(info: Any) -> str:
    typ = getattr(info.data_type, "__name__", str(info.data_type))
    parts = [typ]
    if info.required and info.default_value is None:
        parts.append("required")
    else:
        parts.append(f"default {info.default_value!r}")
    if info.minimum is not None or info.maximum is not None:
        lo = "-inf" if info.minimum is None else info.minimum
        hi = "inf" if info.maximum is None else info.maximum
        parts.append(f"range [{lo}, {hi}]")
    if info.choices:
        parts.append("one of " + "|".join(map(str, info.choices)))
    return ", ".join(parts) + (f" — {info.description}" if info.description else "")


def cmd_validate(args: argparse.Namespace) -> int:
    library = _library(args.files)
    library.check_builds()
    names = library.names()
    shown = ", ".join(names[:40]) + (f", … and {len(names) - 40} more" if len(names) > 40 else "")
    print(f"ok: {len(names)} trees valid ({shown})")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from harvest_bt.viz.dot import render, to_dot
    from harvest_bt.viz.text import ascii_tree

    root = _library(args.trees).build(args.name, overrides=_parse_sets(args.set))
    if args.format == "ascii":
        text = ascii_tree(root)
        return _emit(text.encode(), args.out, binary=False)
    dot = to_dot(root, title=args.name)
    data = dot.encode() if args.format == "dot" else render(dot, args.format)
    return _emit(data, args.out, binary=args.format == "png")


def cmd_export(args: argparse.Namespace) -> int:
    from harvest_bt.viz.btcpp import to_btcpp_xml

    root = _library(args.trees).build(args.name, overrides=_parse_sets(args.set))
    return _emit(to_btcpp_xml(root, args.name).encode(), args.out, binary=False)


def _emit(data: bytes, out: str | None, binary: bool) -> int:
    if out:
        from harvest_bt.outputs import OutputError, write_atomic

        target = Path(out)
        blocking = next((a for a in target.parents if a.exists() and not a.is_dir()), None)
        if blocking is not None:
            raise UsageError(f"--out {out}: {blocking} is a file, not a folder")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)  # as run's --out: a new folder is made
            write_atomic(target, data)
        except (OSError, OutputError) as err:
            reason = err.strerror if isinstance(err, OSError) and err.strerror else err
            raise UsageError(f"--out {out}: {reason}") from err
        print(f"wrote {out}", file=sys.stderr)
    elif binary:
        raise UsageError("binary formats need --out FILE")
    else:
        sys.stdout.write(data.decode())
        if not data.endswith(b"\n"):
            sys.stdout.write("\n")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    from harvest_bt.drivers.profiles import ProfileError, load_profile
    from harvest_bt.metrics import format_summary
    from harvest_bt.run import RunInterrupted
    from harvest_bt.session import Session
    from tqdm import tqdm

    if args.seed is not None and args.seed < 0:
        raise UsageError(f"--seed must be ≥ 0, got {args.seed}")
    if args.max_ticks < 1:
        raise UsageError(f"--max-ticks must be ≥ 1, got {args.max_ticks}")
    try:
        profile = load_profile(args.profile)
    except ProfileError as err:
        raise UsageError(str(err)) from err
    session = Session.create(args.name, profile, trees=args.trees or (), config=_run_config(args, profile),
                             params=_parse_sets(args.set))
    from harvest_bt.detection.checkpoints import DetectorCheckpointError
    from harvest_bt.drivers.realsense import RealSenseError
    from harvest_bt.outputs import OutputError, check_output_dir

    out_dir = Path(args.out or f"runs/{args.name}")
    try:
        check_output_dir(out_dir)  # a bad or busy --out is refused before the drivers start
        drivers = session.open_drivers(seed=args.seed)
    except (ValueError, FileNotFoundError, DetectorCheckpointError, RealSenseError, OutputError) as err:
        raise UsageError(str(err)) from err
    print(f"tree '{args.name}' on profile '{profile.name}'; policy: {_describe(drivers.policy)}; "
          f"detector: {_describe(drivers.detector)}; output: {out_dir}")

    progress = tqdm(unit=" ticks", leave=False, dynamic_ncols=True, disable=not sys.stderr.isatty())

    def on_attempt(a: dict) -> None:
        outcome = "success" if a["success"] else f"failure ({a['failure_reason']})"
        ct = f", cycle {a['cycle_time_s']:.1f} s" if a.get("cycle_time_s") is not None else ""
        progress.write(f"  attempt {a['attempt']:2d}: fruit {a['fruit_id']}, φ={a['phi']:.2f}: {outcome}{ct}")

    def on_tick(tick: int, clock_s: float) -> None:
        progress.update(1)
        if tick % 12 == 0:
            progress.set_postfix_str(f"run clock {clock_s:.1f} s", refresh=False)

    try:
        report = session.run(drivers, out_dir=out_dir, max_ticks=args.max_ticks, on_attempt=on_attempt,
                             on_tick=on_tick)
    except RunInterrupted as stopped:  # the dumps are written: report as for any other end
        report = stopped.report
    except OutputError as err:  # another run claimed --out after the check above
        raise UsageError(str(err)) from err
    finally:
        progress.close()
        drivers.close()
    left = report.summary.get("fruits_left")
    print(f"episode ended: {report.end_reason}" + ("" if left is None else f"; fruits left on the tree: {len(left)}"))
    print(format_summary(report.summary))
    rtf = report.sim_time_s / report.wall_time_s if report.wall_time_s > 0 else float("inf")
    print(f"{report.result.ticks} ticks, {report.sim_time_s:.1f} s run clock in {report.wall_time_s:.1f} s wall "
          f"(real-time factor {rtf:.1f}x)")
    print("wrote " + ", ".join(str(p) for p in report.files.values()))
    if report.write_errors:
        more = f" (and {len(report.write_errors) - 1} more)" if len(report.write_errors) > 1 else ""
        print(f"harvest-bt: {report.write_errors[0]}{more}; the files listed above are complete", file=sys.stderr)
    if report.error is not None:
        print(f"harvest-bt: fault: {report.error}; tree halted, drivers stopped", file=sys.stderr)
        return EXIT_FAULT
    if report.result.interrupted is not None:
        print(f"harvest-bt: interrupted by {signal_name(report.result.interrupted)}: tree halted, drivers "
              f"stopped, the dumps written to {out_dir}", file=sys.stderr)
        return 128 + report.result.interrupted
    failed = report.result.status.name == "FAILURE"  # the tree's own verdict: its root failed
    if failed:
        print(f"harvest-bt: {report.end_reason}", file=sys.stderr)
    return EXIT_FAULT if report.write_errors or failed else 0


def _describe(driver: Any) -> str:
    """A driver for the run's first line: its name and class, or "none"."""
    if driver is None:
        return "none"
    name = getattr(driver, "name", None)
    return f"{name} ({type(driver).__name__})" if name else type(driver).__name__


def detector_edit(value: str, profile: Any) -> dict[str, Any]:
    """The profile config edit of ``--detector ground_truth|CKPT|shipped:NAME``."""
    if "detector" not in profile.config:
        raise UsageError(f"profile '{profile.name}' takes no --detector")
    if value == "ground_truth":
        current = dict(profile.config.get("detector") or {})
        return current if current.get("type") == "ground_truth" else {"type": "ground_truth"}
    return {"type": "learned", "checkpoint": value}


def device_edits(device: str, profile: Any, edits: dict[str, Any] | None = None) -> dict[str, Any]:
    """``edits`` (the profile config edits so far) with ``--device`` set on the checkpoint policy and
    the learned detector, where the profile (as edited) has them; checked first (one line)."""
    from harvest_bt.devices import resolve_device

    try:
        resolve_device(device)
    except ValueError as err:
        raise UsageError(f"--device: {err}") from err
    edits = dict(edits or {})
    for key, kind in (("policy", "act"), ("detector", "learned")):
        entry = dict(edits.get(key, profile.config.get(key)) or {})
        if entry.get("type", "learned" if key == "detector" else None) == kind:
            edits[key] = {**entry, "device": device}
    return edits


def _run_config(args: argparse.Namespace, profile: Any) -> dict[str, Any]:
    """The profile config edits of `run`'s --layout, --seed, --policy and --detector."""
    edits: dict[str, Any] = {}
    if "layout" in profile.config:
        # --layout picks a preset; --seed alone generates a layout from the seed
        if args.layout is not None:
            edits["layout"] = args.layout
        elif args.seed is not None:
            edits["layout"] = None
    elif args.layout is not None:
        raise UsageError(f"profile '{profile.name}' has no layouts (--layout is for the sim profile)")
    if args.policy is not None:
        if "type" not in (profile.config.get("policy") or {}):  # the mock's servo policy is not replaceable
            raise UsageError(f"profile '{profile.name}' takes no --policy")
        edits["policy"] = ({"type": "demonstrator"} if args.policy == "demonstrator"
                           else {"type": "act", "checkpoint": args.policy})
    if args.detector is not None:
        edits["detector"] = detector_edit(args.detector, profile)
    return device_edits(args.device, profile, edits) if args.device is not None else edits


def cmd_collect(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError
    from harvest_bt.learning.collection.collect import collect

    from harvest_bt.learning.workers import WorkersError

    options = {"overwrite": args.overwrite, "masks": not args.no_masks, "profile": args.profile,
               "layouts": args.layouts, "attempts": args.attempts, "workers": worker_count(args),
               "address": args.address}
    if args.image_shape:
        options["image_shape"] = tuple(args.image_shape)
    if args.learner:
        options["learner"] = args.learner
    if args.detector is not None:
        from harvest_bt.drivers.profiles import load_profile

        try:
            options["detector"] = detector_edit(args.detector, load_profile(args.profile))
        except ValueError as err:  # ProfileError
            raise UsageError(str(err)) from err
    if args.offset:
        if args.learner:
            raise UsageError("--offset and --learner: one learner per collection (the offset demonstrator or a checkpoint)")
        options["offset"] = _value_range(args.offset, float, f"--offset {args.offset!r}: expected MIN:MAX metres off "
                                                            "the approach line, e.g. 0.005:0.025")
    if args.teleop:
        options["teleop"] = {"type": args.teleop, "config": _parse_sets(args.teleop_config or [], "--teleop-config"),
                             **({"mapping": args.teleop_mapping} if args.teleop_mapping else {}),
                             **({"step": args.teleop_step} if args.teleop_step is not None else {})}
    elif args.teleop_config or args.teleop_mapping or args.teleop_step is not None:
        raise UsageError("--teleop-config, --teleop-mapping and --teleop-step need --teleop TYPE")
    if args.handover:
        if not (args.learner or args.offset):
            raise UsageError("--handover needs --learner or --offset (what drives until the handover)")
        options["handover"] = _value_range(args.handover, int, f"--handover {args.handover!r}: expected FIRST:LAST "
                                                                "executed steps, e.g. 12:72")
    try:
        report = collect(Path(args.out), args.episodes, seed=args.seed, resume=not args.no_resume,
                         progress=True, **options)
    except (FileExistsError, FileNotFoundError, ValueError, DetectorCheckpointError, WorkersError) as err:  # ProfileError: a ValueError
        raise UsageError(str(err)) from err
    print(report.format())
    return 130 if report.interrupted else (0 if report.complete else EXIT_FAULT)


def _value_range(text: str, cast: type, error: str) -> tuple:
    """``A:B`` (or one number, both ends) as a (low, high) pair of ``cast``; else a UsageError ``error``."""
    parts = text.split(":")
    try:
        if len(parts) <= 2:
            return cast(parts[0]), cast(parts[-1])
    except ValueError:
        pass
    raise UsageError(error)


def cmd_merge_datasets(args: argparse.Namespace) -> int:
    from harvest_bt.learning.collection.merge import merge_datasets

    try:
        report = merge_datasets([Path(d) for d in args.datasets], Path(args.out))
    except (FileExistsError, FileNotFoundError, ValueError) as err:
        raise UsageError(str(err)) from err
    print(report)
    return 0


def add_worker_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--workers N`` and ``--address ADDR``: the command's {what} as Ray tasks."""
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help=f"run the {what} on N Ray workers (default 1: in this process, without Ray; with "
                        "--address: all the cluster's CPUs)")
    p.add_argument("--address", default=None, metavar="HOST:PORT",
                   help="an existing Ray cluster's head (also RAY_ADDRESS with --workers > 1); 'auto': the local one")


def worker_count(args: argparse.Namespace) -> int | None:
    """``--workers`` checked: None (all of a cluster's CPUs) only with ``--address``."""
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be ≥ 1, got {args.workers}")
    return args.workers if args.workers is not None or args.address else 1


def cmd_eval(args: argparse.Namespace) -> int:
    from harvest_bt.detection.checkpoints import DetectorCheckpointError
    from harvest_bt.drivers.profiles import load_profile
    from harvest_bt.learning.evaluation.evaluate import evaluate, parse_layouts, parse_methods, parse_seeds
    from harvest_bt.learning.workers import WorkersError

    try:
        methods = parse_methods(args.methods)
        seeds = parse_seeds(args.seed)
        profile = load_profile(args.profile)
        if args.detector is not None:
            profile = profile.with_config({"detector": detector_edit(args.detector, profile)})
        if args.device is not None:
            profile = profile.with_config(device_edits(args.device, profile))
        report = evaluate(methods, Path(args.out), cases=args.cases, seed=seeds[0] if len(seeds) == 1 else seeds,
                          tree=args.tree, progress=True, trees=args.trees, layouts=parse_layouts(args.layouts),
                          queries=args.queries, profile=profile, workers=worker_count(args), address=args.address)
    except (FileNotFoundError, ValueError, DetectorCheckpointError, WorkersError) as err:
        raise UsageError(str(err)) from err
    print(report.format())
    return 130 if report.interrupted else (0 if report.complete else EXIT_FAULT)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # as given (train-policy --gpus relaunches it)
    # The application's one process-wide setting: MuJoCo renders headless (EGL, Mesa on a CPU) unless
    # the user chose a GL backend; it must be set before mujoco is first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    logging.basicConfig(level=logging.WARNING if not getattr(args, "verbose", False) else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    from harvest_bt.drivers.profiles import ProfileError
    from harvest_bt.tree.errors import TreeLoadError
    from harvest_bt.tree.plugins import PluginError
    from harvest_bt.viz.dot import GraphvizMissing

    try:
        with sigterm_as_interrupt():  # SIGTERM and SIGHUP end every command as Ctrl-C does
            return args.func(args)
    except TreeLoadError as err:
        for e in err.errors:
            print(e, file=sys.stderr)
        print(f"harvest-bt: {len(err.errors)} error(s)", file=sys.stderr)
        return EXIT_USAGE
    except UsageError as err:
        print(f"harvest-bt: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except (GraphvizMissing, PluginError, ProfileError) as err:
        print(f"harvest-bt: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt as exc:  # before a command's own handling (e.g. while drivers start)
        print(f"harvest-bt: interrupted by {signal_name(signal_number(exc))}", file=sys.stderr)
        return exit_status(exc)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="harvest-bt", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    def with_trees(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
        p.add_argument("--trees", action="append", metavar="PATH",
                       help="extra tree file or directory (repeatable; also $HARVEST_BT_TREE_PATH)")
        return p

    p = with_trees(sub.add_parser("list", help="trees with their files; node types with their parameters"))
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("validate", help="load and check tree files (default: the shipped trees)")
    p.add_argument("files", nargs="*", help="tree files or directories, checked with the shipped trees")
    p.set_defaults(func=cmd_validate)

    p = with_trees(sub.add_parser("show", help="draw a tree"))
    p.add_argument("name")
    p.add_argument("--format", choices=("ascii", "dot", "svg", "png"), default="ascii")
    p.add_argument("--out", help="write to FILE instead of stdout")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a tree parameter")
    p.set_defaults(func=cmd_show)

    p = with_trees(sub.add_parser("export", help="export a tree for other tools"))
    p.add_argument("name")
    p.add_argument("--format", choices=("btcpp",), default="btcpp", help="BehaviorTree.CPP v4 XML (Groot2)")
    p.add_argument("--out", help="write to FILE instead of stdout")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a tree parameter")
    p.set_defaults(func=cmd_export)

    p = with_trees(sub.add_parser("run", help="run a named tree on a driver profile"))
    p.add_argument("name")
    p.add_argument("--profile", default="sim", help="driver profile name or file (default: sim, the MuJoCo canopy)")
    p.add_argument("--layout", default=None, help="a preset layout of the sim profile (sparse, moderate, dense, clustered)")
    p.add_argument("--policy", default=None, metavar="CHECKPOINT",
                   help="instead of the profile's policy: a LeRobot checkpoint (harvest-bt train-policy), "
                        "shipped:NAME, or 'demonstrator' (the scripted demonstrator)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the scene and its noise (same seed, same run); without --layout the sim generates a layout from it")
    p.add_argument("--detector", default=None, metavar="CHECKPOINT",
                   help="instead of the profile's detector: a detector checkpoint (train-detector), shipped:NAME, "
                        "or 'ground_truth' (the sim's ground truth)")
    p.add_argument("--out", default=None, help="output directory (default: runs/NAME)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="override a tree parameter")
    p.add_argument("--max-ticks", type=int, default=200_000)
    p.add_argument("-v", "--verbose", action="store_true")
    add_device_options(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("collect", help="record demonstrations with the scripted demonstrator or a teleoperator "
                                       "(LeRobotDataset v3)")
    p.add_argument("--episodes", type=int, required=True, help="demonstrations to keep (failed ones are dropped)")
    p.add_argument("--out", required=True, help="dataset directory (resumed if it exists)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated layouts")
    p.add_argument("--profile", default="sim",
                   help="driver profile name or file (default: sim; its 'demonstrator' options drive the demonstrations)")
    from harvest_bt.drivers.sim.canopies import LAYOUT_CHOICES

    p.add_argument("--layouts", choices=LAYOUT_CHOICES, default="mixed",
                   help="canopies of the tries: 'mixed' (default) draws each one's fruit count, leaf density and "
                        "clustering from the range of the four evaluation layouts; 'occluded' puts every fruit "
                        "behind 2-4 front leaves (the occlusion experiment's hard end, its seeds never used); "
                        "'fixed' uses the generator's defaults (6 fruits, leaf density 0.35, no clusters; "
                        "datasets collected before 'mixed')")
    p.add_argument("--attempts", type=int, default=1, metavar="N",
                   help="attempts per canopy (default 1: a first attempt on a fresh canopy); N > 1 runs the harvest "
                        "tree on to N attempts and keeps every successful one as an episode (with --learner: every "
                        "attempt handed over, each at its own step)")
    p.add_argument("--detector", default=None, metavar="CHECKPOINT",
                   help="the detector e_t is recorded from, instead of the profile's: a detector checkpoint, "
                        "shipped:NAME, or 'ground_truth' (how the shipped policy's demonstrations were recorded)")
    p.add_argument("--no-resume", action="store_true", help="refuse an existing dataset instead of continuing it")
    p.add_argument("--overwrite", action="store_true", help="delete an existing dataset first")
    p.add_argument("--image-shape", type=int, nargs=2, metavar=("H", "W"), help="recorded image size (default 96 128)")
    p.add_argument("--no-masks", action="store_true",
                   help="do not record the fruit-mask image (observation.images.masks, the act-mask baseline's input)")
    p.add_argument("--learner", metavar="CHECKPOINT",
                   help="recovery demonstrations: this policy drives each attempt until the handover, the "
                        "demonstrator finishes it, and only the demonstrator's part is kept")
    p.add_argument("--offset", metavar="MIN:MAX",
                   help="offset recovery demonstrations: the demonstrator aims MIN to MAX metres (drawn per try, "
                        "in any direction across the approach line) off the line until the handover, then comes "
                        "back onto it; only that part is kept")
    p.add_argument("--handover", metavar="FIRST:LAST",
                   help="with --learner or --offset: the executed action at which the demonstrator takes over, "
                        "drawn per try and attempt (default 12:72 with --learner, 1 to 6 s at 12 Hz; 20:52 with --offset)")
    p.add_argument("--teleop", metavar="TYPE",
                   help="teleoperated demonstrations: a LeRobot teleoperator (so101_leader, koch_leader, gamepad, "
                        "keyboard_ee, ...; harvest_bt_replay replays a recording) gives every executed action of the "
                        "policy phase instead of the demonstrator")
    p.add_argument("--teleop-config", action="append", metavar="KEY=VALUE",
                   help="a field of the teleoperator's LeRobot config (port=/dev/ttyACM0, id=leader, path=FILE); repeat")
    p.add_argument("--teleop-mapping", choices=("joint", "cartesian"),
                   help="joint: a leader arm of the follower's design (its <joint>.pos readings, degrees, are the "
                        "follower's joint targets); cartesian: gamepad/keyboard deltas in the base frame (default: "
                        "cartesian for gamepad and keyboards, joint otherwise)")
    p.add_argument("--teleop-step", type=float, metavar="M",
                   help="with the cartesian mapping: metres per control period at full deflection (default 0.01)")
    add_worker_options(p, "tries")
    p.set_defaults(func=cmd_collect)

    p = sub.add_parser("merge-datasets", help="merge collected datasets into one (LeRobot's aggregate_datasets)")
    p.add_argument("datasets", nargs="+", help="dataset directories (harvest-bt collect), same features and fps")
    p.add_argument("--out", required=True, help="the merged dataset's directory (must not exist)")
    p.set_defaults(func=cmd_merge_datasets)

    add_policy_commands(sub)

    p = with_trees(sub.add_parser("eval", help="evaluate methods on the preset layouts (the paper's Tables I and II)"))
    p.add_argument("--methods", required=True,
                   help="name=CHECKPOINT,... (an ACT checkpoint per method); 'demonstrator' = the scripted demonstrator")
    p.add_argument("--cases", type=int, default=25, help="attempts per method")
    p.add_argument("--seed", default="0",
                   help="varies the layouts and the sensor/detector noise reproducibly (0: the four presets "
                        "themselves; n: variant n of each preset); several (0,2,6-8) pool their layouts")
    p.add_argument("--layouts", default="protocol",
                   help="protocol (the paper's four: sparse, moderate, dense, clustered), occlusion (the occlusion "
                        "experiment: occlusion-0..3, every fruit behind 0, 1, 2 or 4 front leaves) or layout names, "
                        "comma-separated")
    p.add_argument("--tree", default="harvest")
    p.add_argument("--profile", default="sim",
                   help="driver profile name or file with layouts and a policy (default: sim, the MuJoCo canopy)")
    p.add_argument("--detector", default=None, metavar="CHECKPOINT",
                   help="instead of the profile's detector: a detector checkpoint, shipped:NAME, or 'ground_truth'")
    p.add_argument("--out", default="runs/eval")
    p.add_argument("--queries", action="store_true",
                   help="also log every policy query beside the scripted demonstrator's chunk from the same state "
                        "(METHOD/queries.jsonl) and each method's lateral gain (eval.json)")
    add_worker_options(p, "episodes")
    add_device_options(p)
    p.set_defaults(func=cmd_eval)
    add_detector_commands(sub)
    add_label_commands(sub)
    add_convert_command(sub)
    add_self_train_command(sub)
    return parser


if __name__ == "__main__":
    sys.exit(main())
