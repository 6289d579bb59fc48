"""The ``rrtpi-mj`` command line: ``run ROBOT [...]`` for every registered robot, ``render``, ``figures``,
``reproduce`` and ``compare``."""

from __future__ import annotations

import argparse
import contextlib
import difflib
import os
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import RRTPIError

__all__ = ["build_parser", "main"]


def _int_at_least(minimum: int):
    """An argparse type: an integer >= minimum, with a message that says so."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_non_negative_int = _int_at_least(0)


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _noise_levels(text: str) -> tuple[float, ...]:
    """An argparse type: one or more noise levels >= 0, comma-separated."""
    levels = tuple(_non_negative_float(part.strip()) for part in text.split(",") if part.strip())
    if not levels:
        raise argparse.ArgumentTypeError(f"expected numbers >= 0 separated by commas, got {text!r}")
    return tuple(dict.fromkeys(levels))


def _batch(text: str) -> int | str:
    """An argparse type: a positive integer or "auto"."""
    if text == "auto":
        return "auto"
    return _positive_int(text)


def _add_algorithm_options(parser: argparse.ArgumentParser, default_best: str) -> None:
    from rrtpi_mj.rrst import TERMINAL_NEAREST
    from rrtpi_mj.rrtpi import BEST_LEAF_RULES

    group = parser.add_argument_group("RRTPI")
    group.add_argument(
        "--iterations", type=_positive_int, default=5, help="RRTPI iterations: a new tree and a new V each (default 5)"
    )
    group.add_argument("--samples", type=_positive_int, default=3000, help="nodes added to each tree (default 3000)")
    group.add_argument(
        "--particles",
        type=_positive_int,
        default=20000,
        help="M, particles approximating g proportional to V (default 20000)",
    )
    group.add_argument(
        "--seed",
        type=_non_negative_int,
        default=0,
        help="seed of every random choice; same seed, same result (default 0)",
    )
    group.add_argument(
        "--best",
        choices=BEST_LEAF_RULES,
        default=default_best,
        help="which tree node is 'best': the highest-V node (the paper's), the goal "
        "node whose parent has the highest V, or the goal node with the "
        f"shortest tree path (default {default_best})",
    )
    group.add_argument(
        "--terminal-nearest",
        choices=TERMINAL_NEAREST,
        default="live",
        help="a sample whose nearest node is terminal: extend the nearest live node "
        "(default live) or skip it (the paper's code; can stall once g "
        "concentrates next to the goal)",
    )
    group.add_argument(
        "--paper-sampling",
        action="store_true",
        help="sample g's particles themselves, as the paper's code does (default: each sample a "
        "particle plus a kernel offset, so that dense trees never run out of targets)",
    )
    group.add_argument(
        "--batch",
        type=_batch,
        default="auto",
        help="extensions per tree-growing round, a speed knob: every batch grows the tree of "
        "Algorithm 2 (batch 1); auto (the default) grows the round with the tree (len(tree) // 16, at most 512)",
    )
    group.add_argument(
        "--goal-bias",
        type=_non_negative_float,
        default=None,
        help="fraction of tree samples drawn from goal states found by IK (default the robot's: 0 for puddle "
        "and reacher, as in the paper; 0.05 for the MJCF arms)",
    )
    group.add_argument(
        "--tolerance",
        type=_non_negative_float,
        default=1e-3,
        help="FPE stops when V changes less than this on the samples (default 1e-3)",
    )
    group.add_argument(
        "--max-fpe-iterations",
        type=_positive_int,
        default=None,
        help="FPE's cap on regressions per iteration (default the MDP's: 500 paper, 1000 control)",
    )
    out = parser.add_argument_group("output")
    out.add_argument(
        "--out", type=Path, default=None, help="output directory (default runs/<robot>-<preset>-<controller>-seed<S>)"
    )
    out.add_argument("--force", action="store_true", help="replace a non-empty output directory")
    out.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the interrupted run in DIR from its last finished iteration; every other option is read "
        "back from DIR (only --quiet and --video may be added)",
    )
    out.add_argument("--no-figures", action="store_true", help="skip the PNG plots")
    out.add_argument(
        "--video", action="store_true", help="also render video.mp4: the robot replaying the plan (see render)"
    )
    out.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_robot_parser(robots: Any, name: str) -> None:
    from rrtpi_mj.domains import robot_class

    cls = robot_class(name)
    parser = robots.add_parser(
        name,
        help=cls.summary,
        description=f"RRTPI on {cls.summary}. Writes metrics.json, best_path.csv, tree.npz and PNG "
        "figures into the output directory. Controllers: " + ", ".join(cls.CONTROLLERS) + ".",
    )
    world = parser.add_argument_group("robot")
    world.add_argument(
        "--preset",
        choices=list(cls.PRESETS),
        default=cls.DEFAULT_PRESET,
        help="; ".join(f"{k}: {v}" for k, v in cls.PRESET_HELP.items()) + f" (default {cls.DEFAULT_PRESET})",
    )
    world.add_argument(
        "--controller",
        choices=list(cls.CONTROLLERS),
        default=cls.CONTROLLERS[0],
        help="local controller: "
        + "; ".join(f"{k}: {v}" for k, v in cls.CONTROLLER_HELP.items())
        + f" (default {cls.CONTROLLERS[0]})",
    )
    world.add_argument(
        "--noise-std",
        type=_non_negative_float,
        default=0.0,
        help="Gaussian noise on the servo setpoint per extension, state units (physics controllers only; default 0)",
    )
    world.add_argument(
        "--step", type=_positive_float, default=None, help="extension step length (default: the controller's)"
    )
    world.add_argument(
        "--horizon", type=_positive_int, default=None, help="physics steps per extension (default: the robot's)"
    )
    world.add_argument(
        "--layout",
        type=Path,
        default=None,
        metavar="FILE",
        help="a JSON or TOML file with any of start, bounds, goal and hazards (regions as in metrics.json's "
        "config), replacing the preset's; see examples/",
    )
    world.add_argument(
        "--mdp",
        choices=("paper", "control"),
        default="paper",
        help="the reward model: paper (gamma 0.9, -1 per step, +100 goal, -30 hazard; the default) or control "
        "(gamma 0.98, hazard below every path's return, envelope regressor: a V the closed-loop policy follows; "
        "see rrtpi_mj.mdp)",
    )
    world.add_argument(
        "--policy-starts",
        type=_non_negative_int,
        default=None,
        help="also roll the policy out from this many random starts and record its reach rate and length ratio "
        "in metrics.json (default 20 with --mdp control, else 0)",
    )
    cls.add_cli_options(world)
    _add_algorithm_options(parser, cls.DEFAULT_BEST)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``rrtpi-mj``."""
    from rrtpi_mj import __version__
    from rrtpi_mj.domains import ROBOTS

    parser = argparse.ArgumentParser(
        prog="rrtpi-mj",
        description="RRTPI: policy iteration with samples from Rapidly-exploring Random Trees, on MuJoCo robots.",
    )
    parser.add_argument("--version", action="version", version=f"rrtpi-mj {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    run = commands.add_parser(
        "run",
        help="run RRTPI on a robot and write metrics, the best path and plots",
        description="Run RRTPI on a robot model.",
    )
    robots = run.add_subparsers(dest="robot", metavar="ROBOT", required=True)
    for name in ROBOTS:
        _add_robot_parser(robots, name)

    render = commands.add_parser(
        "render",
        help="render a run's plan (or best path) to an MP4 video (headless)",
        description="Replay a run's plan (its simulated motions; a run without one: its best path through the "
        "robot's own local controller) in MuJoCo and write "
        "an H.264 MP4, with the final tree drawn into the scene (edges coloured by V) and the path in red. "
        "Needs no display: with none, MuJoCo renders through EGL.",
    )
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="the output directory of `rrtpi-mj run`")
    _add_video_options(render)
    render.add_argument("--out", type=Path, default=None, help="the MP4 to write (default RUN_DIR/video.mp4)")
    render.add_argument("--strip", type=Path, default=None, help="also write a PNG of 4 frames side by side")
    render.add_argument("--quiet", action="store_true", help="no progress bar")

    figures = commands.add_parser(
        "figures",
        help="compute and draw the paper's figures (puddle world) and the reacher's",
        description="Figure 1 (an RRT), Figure 2 (the first RRST and its V), Figure 3 (best paths after "
        "1 x 15000 and 5 x 3000 samples) and the reacher's V and workspace, each computed from the seed.",
    )
    figures.add_argument(
        "--out",
        type=Path,
        default=Path("runs/figures"),
        help="directory (default runs/figures; --out docs/figures refreshes the README's figures)",
    )
    figures.add_argument("--seed", type=_non_negative_int, default=0, help="seed of every run (default 0)")
    figures.add_argument(
        "--controller",
        choices=("kinematic", "pd"),
        default="kinematic",
        help="the puddle world's local controller (default kinematic, the paper's)",
    )
    figures.add_argument("--quick", action="store_true", help="a tenth of the samples: a fast preview")

    from rrtpi_mj.domains import ROBOTS, robot_class
    from rrtpi_mj.experiments.methods import METHODS

    reproduce = commands.add_parser(
        "reproduce",
        help="the paper's Section 5: 1 x 15000 against 5 x 3000 samples over seeds",
        description="RRTPI on the paper preset (or --robot/--preset), 1 iteration x 15000 samples against "
        "5 x 3000 (--total), each over --runs seeds, for each --methods and --noise-std level; writes "
        "results.jsonl (resumable), summary.md, summary.csv and plot.png.",
    )
    reproduce.add_argument("--runs", type=_positive_int, default=15, help="seeds per configuration (default 15)")
    reproduce.add_argument(
        "--total", type=_positive_int, default=15000, help="transitions N: 1 x N against 5 x N/5 (default 15000)"
    )
    reproduce.add_argument(
        "--methods",
        default="rrtpi",
        help="comma-separated tree methods (default rrtpi; rrtpi-star adds RRST* rewiring)",
    )
    compare = commands.add_parser(
        "compare",
        help="RRTPI against its baselines at the same numbers of transitions",
        description="Every method at every budget of total transitions over --runs seeds; tree methods "
        "split a budget into 5 trees. Writes results.jsonl (resumable), summary.md, summary.csv and "
        "plot.png (length against samples).",
    )
    compare.add_argument("--runs", type=_positive_int, default=5, help="seeds per method and budget (default 5)")
    compare.add_argument(
        "--budgets", default="3000,7500,15000", help="total transitions, comma-separated (default 3000,7500,15000)"
    )
    compare.add_argument(
        "--methods", default=",".join(METHODS), help=f"comma-separated, from {', '.join(METHODS)} (default all)"
    )
    controllers = list(dict.fromkeys(c for name in ROBOTS for c in robot_class(name).CONTROLLERS))
    each = "; ".join(f"{name}: {', '.join(robot_class(name).CONTROLLERS)}" for name in ROBOTS)
    for sub, default_out in ((reproduce, "runs/reproduce"), (compare, "runs/compare")):
        sub.add_argument("--robot", choices=list(ROBOTS), default="puddle", help="the robot (default puddle)")
        sub.add_argument(
            "--preset", default=None, help="the robot's preset (default the robot's: paper for the puddle world)"
        )
        sub.add_argument(
            "--controller",
            choices=controllers,
            default=None,
            help=f"the robot's local controller ({each}); default kinematic for the puddle world (the paper's, "
            "pd is the same in MuJoCo physics), else the robot's first",
        )
        sub.add_argument(
            "--noise-std",
            type=_noise_levels,
            default=(0.0,),
            help="setpoint noise of a physics controller; several levels comma-separated, each its own rows "
            "(default 0)",
        )
        sub.add_argument(
            "--batch",
            type=_batch,
            default="auto",
            help="extensions per RRST round, a speed knob (every batch grows Algorithm 2's tree); "
            "default auto: len(tree) // 16",
        )
        sub.add_argument("--backend", choices=("local", "ray"), default="local", help="local process pool or Ray")
        sub.add_argument(
            "--workers", type=_positive_int, default=None, help="processes or Ray CPUs (default all cores)"
        )
        sub.add_argument("--address", default=None, help="a running Ray cluster's address (backend ray)")
        sub.add_argument("--out", type=Path, default=None, help=f"directory (default {default_out}-<controller>)")
        sub.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def _experiment(args: argparse.Namespace) -> int:
    from rrtpi_mj.domains import ROBOTS, robot_class
    from rrtpi_mj.errors import ConfigurationError
    from rrtpi_mj.experiments.methods import METHODS, TREE_METHODS
    from rrtpi_mj.experiments.reproduce import PAPER, compare_jobs, configs_for, reproduce_jobs, run_experiment

    robot = args.robot
    cls = robot_class(robot)
    preset = args.preset or cls.DEFAULT_PRESET
    if args.controller is not None and args.controller not in cls.CONTROLLERS:
        others = [name for name in ROBOTS if args.controller in robot_class(name).CONTROLLERS]
        raise ConfigurationError(
            f"--controller {args.controller} is not a controller of the {robot} robot; its controllers are "
            f"{', '.join(cls.CONTROLLERS)}" + (f" (--robot {others[0]} has {args.controller})" if others else "")
        )
    controller = args.controller or ("kinematic" if robot == "puddle" else cls.CONTROLLERS[0])
    levels = args.noise_std
    for noise in levels:  # bad options fail here, once
        cls.preset(preset, controller=controller, **({"noise_std": noise} if noise else {}))
    noise_part = "-noise" + "_".join(f"{x:g}" for x in levels) if levels != (0.0,) else ""
    suffix = ("" if (robot, preset) == ("puddle", "paper") else f"{robot}-{preset}-") + controller + noise_part
    where = "paper preset" if (robot, preset) == ("puddle", "paper") else f"{robot} {preset} preset"
    noise_title = f", setpoint noise {', '.join(f'{x:g}' for x in levels)}" if levels != (0.0,) else ""
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    allowed = TREE_METHODS if args.command == "reproduce" else METHODS
    bad = [m for m in methods if m not in allowed]
    if bad or not methods:
        raise ConfigurationError(
            f"--methods must be a comma-separated list from {', '.join(allowed)}, got {args.methods!r}"
        )
    if args.command == "reproduce":
        configs = configs_for(args.total)
        jobs = reproduce_jobs(
            args.runs,
            controller,
            configs,
            methods=methods,
            noise_levels=levels,
            robot=robot,
            preset=preset,
            batch=args.batch,
        )
        title = f"Reproduction, {where}, {controller} controller{noise_title}, {args.runs} runs"
        if args.total != 15000:
            suffix += f"-total{args.total}"
        if methods != ["rrtpi"]:
            suffix += "-" + "-".join(methods)
        out = args.out or Path(f"runs/reproduce-{suffix}")
        kind, paper = "configurations", PAPER if (robot, preset, args.total) == ("puddle", "paper", 15000) else None
    else:
        try:
            budgets = [int(b) for b in args.budgets.split(",") if b.strip()]
        except ValueError:
            raise ConfigurationError(f"--budgets must be integers separated by commas, got {args.budgets!r}") from None
        if not budgets or min(budgets) < 5:
            raise ConfigurationError(f"--budgets must be integers >= 5, got {args.budgets!r}")
        jobs = compare_jobs(
            args.runs, controller, budgets, methods, noise_levels=levels, robot=robot, preset=preset, batch=args.batch
        )
        title = f"Baselines, {where}, {controller} controller{noise_title}, {args.runs} runs per point"
        out = args.out or Path(f"runs/compare-{suffix}")
        kind, paper = "samples", None
    started = time.perf_counter()
    _, table = run_experiment(
        jobs,
        out,
        title=title,
        plot=kind,
        paper=paper,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        progress=not args.quiet,
    )
    print(table)
    print(f"wrote {out}/ (results.jsonl, summary.md, summary.csv, plot.png) in {time.perf_counter() - started:.0f} s")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from rrtpi_mj.viz.figures import FigureSpec, write_figures

    spec = FigureSpec(seed=args.seed, controller=args.controller)
    if args.quick:
        spec = FigureSpec(
            rrt_nodes=300,
            rrst_samples=300,
            long_samples=1500,
            short_samples=300,
            reacher_samples=300,
            particles=2000,
            seed=args.seed,
            controller=args.controller,
        )
    started = time.perf_counter()
    write_figures(args.out, spec, report=lambda path: print(f"wrote {path} ({time.perf_counter() - started:.1f} s)"))
    return 0


def _add_video_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fps", type=_positive_int, default=30, help="video frames per second (default 30)")
    parser.add_argument("--size", default="640x480", help="WIDTHxHEIGHT in pixels, both even (default 640x480)")
    parser.add_argument(
        "--speed",
        type=_positive_float,
        default=None,
        help="simulated seconds per video second (default: real time, or faster so the video lasts about 15 s)",
    )


def _render(
    run_dir: Path, out: Path | None, fps: int, size: str, speed: float | None, quiet: bool, strip: Path | None = None
) -> int:
    import numpy as np

    from rrtpi_mj.errors import OutputDirectoryError
    from rrtpi_mj.manifest import read_manifest, record
    from rrtpi_mj.run_directory import load_run
    from rrtpi_mj.viz.video import parse_size, render_video

    width_height = parse_size(size)
    saved = load_run(run_dir)
    if out is None:
        out = saved.directory / "video.mp4"
        if out.exists() and out.name not in read_manifest(saved.directory):
            raise OutputDirectoryError(
                f"{out} exists and was not written by rrtpi-mj (it is not in the run's manifest.json); "
                "move it away or pass --out FILE.mp4"
            )
    seed = int(saved.metrics.get("config", {}).get("seed", 0))
    stats = render_video(
        saved.domain,
        saved.best_path,
        out,
        tree_states=saved.states,
        tree_parents=saved.parents,
        node_values=saved.values,
        fps=fps,
        size=width_height,
        speed=speed,
        progress=not quiet,
        rng=np.random.default_rng(seed),
        strip=strip,
        motions=saved.plan_motions or None,  # the plan's motions when it has any, else the tree path replayed
        substep_seconds=saved.plan_substep_seconds,
    )
    # A video (or strip) inside the run directory is the run's: listed in its manifest, so that
    # --force replaces it with the run, and a resume of the finished run leaves it alone.
    inside = [p.name for p in (out, strip) if p is not None and p.resolve().parent == saved.directory.resolve()]
    if inside:
        record(saved.directory, inside, "render")
    ended = {0: "ends in no terminal region", 1: "ends in the goal", 2: "ends in a hazard"}[stats.terminal]
    print(
        f"wrote {stats.path}: {stats.frames} frames, {stats.width}x{stats.height} at {stats.fps} fps, "
        f"{stats.simulated_seconds:.1f} s simulated at {stats.speed:.2f}x; the replay {ended}; "
        f"rendered at {stats.render_fps:.1f} frames/s"
    )
    return 0


class _ProgressBar:
    """A tqdm bar over all the nodes of all iterations, fed by RRTPI's Progress events."""

    def __init__(self, iterations: int, samples: int, enabled: bool) -> None:
        from tqdm.auto import tqdm

        # disable=None: shown on a terminal, silent when stderr is a file or a pipe (CI logs).
        self.bar = tqdm(
            total=iterations * samples,
            unit="node",
            disable=None if enabled else True,
            dynamic_ncols=True,
            mininterval=0.2,
        )
        self.samples = samples
        self.iteration = 0

    def __call__(self, event: Any) -> None:
        if event.phase == "rrst":
            if event.iteration != self.iteration:
                self.iteration = event.iteration
                self.bar.set_description(f"iteration {event.iteration}/{event.iterations}", refresh=False)
            self.bar.update((event.iteration - 1) * self.samples + event.done - self.bar.n)
        else:
            self.bar.set_postfix_str(f"last FPE: {event.done} regressions", refresh=False)

    def close(self) -> None:
        self.bar.close()


#: the options that may be given with --resume (the rest are read back from the run)
_RESUME_OPTIONS = ("--quiet", "--video")


def _resumed_args(args: argparse.Namespace, argv: Sequence[str]) -> tuple[argparse.Namespace, list[str], Any]:
    """The arguments of the run that ``--resume DIR`` continues, its argv and its checkpoint."""
    from rrtpi_mj.checkpoint import CheckpointError, read_checkpoint
    from rrtpi_mj.errors import ConfigurationError

    run_dir = args.resume
    given = [a for a in argv[2:] if a.startswith("--")]
    extra = [a.split("=")[0] for a in given if a.split("=")[0] not in ("--resume", *_RESUME_OPTIONS)]
    if extra:
        raise ConfigurationError(
            f"--resume reads every option from {run_dir}: drop {', '.join(extra)} (only {', '.join(_RESUME_OPTIONS)} "
            "may be added)"
        )
    saved = read_checkpoint(run_dir)
    if saved.info.get("robot") != args.robot:
        raise ConfigurationError(
            f"{run_dir} holds a run of {saved.info.get('robot')!r}, not {args.robot!r}: "
            f"use `rrtpi-mj run {saved.info.get('robot')} --resume {run_dir}`"
        )
    raw = saved.info.get("argv")
    saved_argv: list[str] = list(raw) if isinstance(raw, list) and all(isinstance(a, str) for a in raw) else []
    if saved_argv[:1] != ["run"]:
        raise CheckpointError(f"{run_dir}/checkpoint/run.json has no valid argv (command line); the file is corrupt")
    try:
        resumed = build_parser().parse_args(saved_argv)
    except SystemExit:
        raise CheckpointError(
            f"{run_dir}/checkpoint/run.json holds a command line this version does not accept: {shlex.join(saved_argv)}"
        ) from None
    resumed.out, resumed.force, resumed.resume = Path(run_dir), True, Path(run_dir)
    resumed.quiet = args.quiet or resumed.quiet
    resumed.video = args.video or resumed.video
    return resumed, saved_argv, saved


def _finished_run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """``--resume`` of a finished run: checked like any resume, then left exactly as it is."""
    resumed, _, saved = _resumed_args(args, argv)
    print(
        f"{args.resume} holds a finished run ({len(saved.trees)} of {resumed.iterations} iterations, metrics.json "
        "written): there is nothing to resume, and nothing was changed."
    )
    if args.video:
        print(f"To render its video: rrtpi-mj render {shlex.quote(str(args.resume))}")
    return 0


def _run_robot(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from rrtpi_mj.checkpoint import run_lock

    with contextlib.ExitStack() as stack:
        if args.resume is not None:
            from rrtpi_mj.checkpoint import CHECKPOINT, CheckpointError
            from rrtpi_mj.errors import ConfigurationError
            from rrtpi_mj.run_directory import check_output_dir

            if not Path(args.resume).is_dir():
                raise ConfigurationError(f"--resume {args.resume}: no such run directory")
            if not (Path(args.resume) / CHECKPOINT / "run.json").is_file():
                raise CheckpointError(
                    f"--resume {args.resume}: it holds no checkpoint/run.json, so it is not a run to resume"
                )
            if (Path(args.resume) / "metrics.json").is_file():
                return _finished_run(args, argv)
            # The directory the run will be written to: refused now, not after the work, if it
            # is the current directory or one above it.
            args.resume = check_output_dir(args.resume, force=True)
            stack.enter_context(run_lock(args.resume))
        return _run_locked(args, argv, stack)


def _layout(args: argparse.Namespace, saved: Any) -> dict[str, Any] | None:
    """The run's layout: read from --layout FILE, or for a resumed run the copy in its checkpoint."""
    if saved is not None:
        return saved.info.get("layout")
    if args.layout is None:
        return None
    from rrtpi_mj.layout import read_layout

    return read_layout(args.layout)


def _world(args: argparse.Namespace, layout: dict[str, Any] | None) -> Any:
    """The robot of ``rrtpi-mj run ROBOT``: its preset with the options (and the layout) given."""
    from rrtpi_mj.domains import robot_class

    cls = robot_class(args.robot)
    overrides: dict[str, Any] = {"controller": args.controller}
    for option in ("step", "horizon"):
        if getattr(args, option) is not None:
            overrides[option] = getattr(args, option)
    if args.noise_std:
        overrides["noise_std"] = args.noise_std
    if getattr(args, "mdp", "paper") != "paper":
        overrides["mdp"] = args.mdp
    overrides.update(cls.cli_overrides(args))
    world = cls.preset(args.preset, **overrides)  # the options' own errors, before the layout's
    if layout is None:
        return world
    from rrtpi_mj.layout import robot_from_layout

    return robot_from_layout(cls, layout, preset=args.preset, where=str(args.layout), **overrides)


def _sig(x: float) -> str:
    """A number to 4 significant digits."""
    return f"{x:#.4g}"


def _report(
    args: argparse.Namespace,
    world: Any,
    result: Any,
    rollout: Any,
    optimum: float | None,
    wall: float,
    policy: dict[str, Any] | None = None,
    plan: Any | None = None,
) -> None:
    """What a person reads after a run: the iterations, the best path and the policy, with units."""
    unit = getattr(world, "state_unit", "")
    joint = " in joint space" if getattr(world, "workspace_names", ()) else ""

    def length(x: float) -> str:
        ratio = f" ({x / optimum:.3f} x the optimum {_sig(optimum)} {unit})" if optimum else ""
        return f"{_sig(x)} {unit}{joint}{ratio}"

    where = args.preset if args.layout is None else f"layout {args.layout}"
    print(
        f"{args.robot}/{where}, {args.controller} controller, {args.iterations} x {args.samples} samples, "
        f"seed {args.seed}"
    )
    head = f"path ({unit})"
    w = len(head)
    print(
        f"{'iter':>4} {'nodes':>7} {'goal nodes':>10} {'FPE its':>7} {'FPE stop':>9} {'seconds':>8} {head:>{w}}  goal"
    )
    for h in result.history:
        print(
            f"{h.iteration:>4} {h.tree_size:>7} {h.goal_nodes:>10} {h.fpe_iterations:>7} {h.fpe_stopped:>9} "
            f"{h.seconds:>8.2f} {_sig(h.best_path_length):>{w}}  {'yes' if h.reached_goal else 'no'}"
        )
    print(
        f"best tree path ({args.best}): length {length(result.path_length())}, "
        f"{'reaches' if result.reached_goal else 'does not reach'} the goal; {wall:.1f} s"
    )
    if joint:
        import numpy as np

        tip = world.workspace(result.best_path())
        tip_length = float(np.linalg.norm(np.diff(tip, axis=0), axis=1).sum())
        print(
            f"  its fingertip moves {_sig(tip_length)} {getattr(world, 'workspace_unit', '')} (straight between nodes)"
        )
    if plan is not None:
        print(
            f"plan (the tree path shortened by the {args.controller} controller's own motions): length "
            f"{length(plan.length)}, {'reaches' if plan.reached_goal else 'does not reach'} the goal; "
            f"{plan.shortcuts_accepted + plan.goal_moves_accepted} of "
            f"{plan.shortcuts_tried + plan.goal_moves_tried} candidates accepted, {plan.seconds:.1f} s"
        )
    print(
        f"closed-loop policy on V: length {length(rollout.length)}, "
        f"{'reaches' if rollout.reached_goal else 'does not reach'} the goal ({rollout.stopped}, {rollout.steps} steps)"
    )
    if policy is not None:
        mean = policy["mean_ratio_to_optimum"]
        print(
            f"closed-loop policy from {policy['starts']} random starts: reaches the goal from "
            f"{100 * policy['reach_rate']:.0f}%" + (f", {mean:.3f} x the optimum from each start" if mean else "")
        )


def _run_locked(args: argparse.Namespace, argv: Sequence[str], stack: contextlib.ExitStack) -> int:
    from rrtpi_mj.checkpoint import CHECKPOINT, restore_result, run_lock, save_iteration, start_checkpoint
    from rrtpi_mj.manifest import remove_entries, remove_entry, unrecorded
    from rrtpi_mj.rrtpi import RRTPI
    from rrtpi_mj.run_directory import check_output_dir, optimal_length, write_run

    saved = None
    if args.resume is not None:
        args, argv, saved = _resumed_args(args, argv)
    name = args.robot
    layout = _layout(args, saved)
    label = args.preset if args.layout is None else Path(args.layout).stem
    out = args.out or Path("runs") / f"{name}-{label}-{args.controller}-seed{args.seed}"
    if saved is None:
        out = check_output_dir(out, force=args.force)
    # --force keeps the files of an earlier finished run here until the new one is complete.
    replaced = out.parent / f".{out.name}.replaced"
    moved_aside = False
    world = _world(args, layout)
    rrtpi = RRTPI(
        world,
        samples=args.samples,
        seed=args.seed,
        particles=args.particles,
        tolerance=args.tolerance,
        max_fpe_iterations=args.max_fpe_iterations,
        terminal_nearest=args.terminal_nearest,
        batch=args.batch,
        best=args.best,
        pdf="paper" if args.paper_sampling else "regularized",
        goal_bias=args.goal_bias,
    )
    resume = None
    if saved is not None:
        if saved.info.get("config") != {**rrtpi.config(), "iterations": args.iterations}:
            from rrtpi_mj.checkpoint import CheckpointError

            raise CheckpointError(
                f"{out} was started with other settings than this version of rrtpi_mj gives the same command "
                "(its checkpoint/run.json config differs); it cannot be resumed exactly: start it again"
            )
        resume = restore_result(rrtpi, saved, args.iterations)
        print(f"resuming {out}: iterations 1-{len(resume.trees)} of {args.iterations} are done", flush=True)
    else:
        if out.exists() and args.force:
            stack.enter_context(run_lock(out))  # refused while another process writes it
            # Only what the earlier run wrote (its manifest) goes; the user's files stay.
            if (out / "metrics.json").is_file():
                # The earlier finished run's files are kept aside until this one is written.
                shutil.rmtree(replaced, ignore_errors=True)
                remove_entries(out, into=replaced)
                moved_aside = True
            else:  # an interrupted run: what it had finished is given up (--force)
                remove_entries(out)
        stack.enter_context(run_lock(out))
        info = {"robot": name, "argv": list(argv), "config": {**rrtpi.config(), "iterations": args.iterations}}
        start_checkpoint(out, {**info, **({"layout": layout} if layout is not None else {})})
    done = 0 if resume is None else len(resume.trees)

    def save(result: Any) -> None:
        nonlocal done
        save_iteration(out, result)
        done = len(result.trees)

    bar = _ProgressBar(args.iterations, args.samples, enabled=not args.quiet)
    started = time.perf_counter()

    def put_back() -> bool:
        """Before any new iteration is saved, an interrupted --force run restores the earlier one."""
        if moved_aside and done == 0 and replaced.is_dir():
            remove_entries(out)  # what the new run wrote
            for entry in replaced.iterdir():
                if (out / entry.name).exists():
                    remove_entry(out / entry.name)  # e.g. the new run's lock folder
                os.replace(entry, out / entry.name)
            replaced.rmdir()
            return True
        return False

    def kept_aside() -> str:
        return f"\nThe earlier run's files are kept in {replaced} until this one finishes." if replaced.is_dir() else ""

    try:
        result = rrtpi.run(args.iterations, callback=bar, resume=resume, on_iteration=save)
    except KeyboardInterrupt:
        bar.close()
        if put_back():
            print(f"\nrrtpi-mj: interrupted before an iteration finished; {out} holds the earlier run", file=sys.stderr)
            return 130
        kept = f"iterations 1-{done} are saved in {out / CHECKPOINT}" if done else "no iteration had finished"
        print(
            f"\nrrtpi-mj: interrupted in iteration {done + 1} of {args.iterations}; {kept}.\n"
            f"Resume with: rrtpi-mj run {name} --resume {shlex.quote(str(out))}{kept_aside()}",
            file=sys.stderr,
        )
        return 130
    except BaseException as exc:
        bar.close()
        if not put_back() and isinstance(exc, RRTPIError):
            note = f"iterations 1-{done} are saved in {out / CHECKPOINT}" if done else "no iteration had finished"
            print(f"rrtpi-mj: the run stopped in iteration {done + 1}: {note}.{kept_aside()}", file=sys.stderr)
        raise
    finally:
        bar.close()
    wall = time.perf_counter() - started
    rollout = result.rollout(seed=args.seed)
    plan = result.plan(seed=args.seed)
    extra = {"robot": name, "preset": args.preset, "command": shlex.join(["rrtpi-mj", *argv]), "wall_seconds": wall}
    if args.layout is not None:
        extra["layout"] = str(args.layout)
    optimum = optimal_length(world)
    if saved is not None:
        extra["resumed_after_iteration"] = len(saved.trees)
    policy_starts = getattr(args, "policy_starts", None)
    if policy_starts is None:
        policy_starts = 20 if getattr(args, "mdp", "paper") == "control" else 0
    if policy_starts:
        extra["policy"] = _policy_from_random_starts(result, world, policy_starts, args.seed)
    write_run(
        result,
        out,
        force=True,
        figures=not args.no_figures,
        extra=extra,
        rollout=rollout,
        optimum=optimum,
        keep=(CHECKPOINT,),
        plan=plan,
    )
    shutil.rmtree(replaced, ignore_errors=True)  # the earlier run (--force) is now replaced
    _report(args, world, result, rollout, optimum, wall, extra.get("policy"), plan)
    others = unrecorded(out)
    print(f"wrote {out}/" + (f" (left alone there, not written by rrtpi-mj: {', '.join(others)})" if others else ""))
    if args.video:
        return _render(out, None, 30, "640x480", None, args.quiet)
    return 0


#: the lattice of an arm's certified optimum from each random start (see _policy_from_random_starts)
RANDOM_START_CELLS = 128


def _policy_from_random_starts(result: Any, world: Any, n: int, seed: int) -> dict[str, Any]:
    """The policy's reach rate and length ratio (to the optimum from each start) from n random starts."""
    import numpy as np

    from rrtpi_mj.policy import evaluate_policy, random_starts
    from rrtpi_mj.run_directory import optimal_length

    def optimum(start: Any) -> float | None:
        # An arm's certified bound costs seconds per start: a coarser lattice (still an upper
        # bound on the optimum, about 0.1 % looser on the reacher) keeps 20 starts affordable.
        return optimal_length(world.with_options(start=tuple(start.tolist())), cells=RANDOM_START_CELLS)

    starts = random_starts(world, n, np.random.default_rng([seed, 13]))
    return {"seed": seed, **evaluate_policy(result.policy(), starts, seed=seed, optimum=optimum).to_dict()}


def _chosen_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost (sub)command parser that ``args`` went through, e.g. that of ``run puddle``."""
    current = parser
    while True:
        subs = [a for a in current._actions if isinstance(a, argparse._SubParsersAction)]
        chosen = getattr(args, subs[0].dest, None) if subs else None
        if not subs or chosen not in subs[0].choices:
            return current
        current = subs[0].choices[chosen]


def _unrecognized(parser: argparse.ArgumentParser, extras: Sequence[str]) -> str:
    """argparse's message for unknown arguments, with the closest valid option of ``parser``."""
    options = [o for action in parser._actions for o in action.option_strings if o.startswith("--")]
    hints = []
    for extra in extras:
        if extra.startswith("-"):
            close = difflib.get_close_matches(extra.split("=")[0], options, n=1, cutoff=0.6)
            if close:
                hints.append(f"{extra.split('=')[0]}: did you mean {close[0]}?")
    return f"unrecognized arguments: {' '.join(extras)}" + ("; " + "; ".join(hints) if hints else "")


def main(argv: Sequence[str] | None = None, *, prog: str | None = None) -> int:
    """Entry point of ``rrtpi-mj``; returns the exit status.

    Args:
        argv: the arguments (default ``sys.argv[1:]``).
        prog: the name a script calls itself in the usage of the (sub)command it runs, e.g.
            ``scripts/run_reacher.py`` for ``run reacher``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if prog is not None:
        path = argparse.Namespace(command=argv[0] if argv else None, robot=argv[1] if len(argv) > 1 else None)
        _chosen_parser(parser, path).prog = prog
    args, extras = parser.parse_known_args(argv)
    if extras:
        # The subcommand's own usage and the closest option, not the top-level usage.
        chosen = _chosen_parser(parser, args)
        chosen.error(_unrecognized(chosen, extras))
    try:
        if args.command == "run":
            return _run_robot(args, argv)
        if args.command in ("reproduce", "compare"):
            return _experiment(args)
        if args.command == "figures":
            return _figures(args)
        if args.command == "render":
            return _render(args.run_dir, args.out, args.fps, args.size, args.speed, args.quiet, args.strip)
    except RRTPIError as exc:
        print(f"rrtpi-mj: error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print("rrtpi-mj: error: out of memory; use fewer --samples or --particles", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "rrtpi-mj: interrupted; a run directory, video or figure is written only once complete "
            "(a sweep keeps its finished runs in results.jsonl and resumes from them)",
            file=sys.stderr,
        )
        return 130
    parser.error(f"unknown command {args.command!r}")
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
