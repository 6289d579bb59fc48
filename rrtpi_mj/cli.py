"""The ``rrtpi-mj`` command line: ``run ROBOT [...]`` for every registered robot, ``render``, ``figures``,
``reproduce`` and ``compare``; it parses arguments, calls ``rrtpi_mj.commands`` and prints."""

from __future__ import annotations

import argparse
import difflib
import inspect
import re
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rrtpi_mj.errors import RRTPIError

__all__ = ["attach_negative_values", "build_parser", "main"]


#: a number as Python's float() reads it (no inf or nan: no option takes those)
_NUMBER = r"[-+]?(?:\d[\d_]*\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
#: a value that starts with "-" but is numbers, e.g. "-0.5,0.25,0.1", "-1e-3" or "-2,-3"
_NEGATIVE_VALUE = re.compile(r"^-(?:\d|\.\d)")
_NUMBER_LIST = re.compile(rf"^{_NUMBER}(?:\s*,\s*{_NUMBER})*\s*,?$")


def attach_negative_values(argv: Sequence[str]) -> list[str]:
    """argv with each value that starts with a minus sign joined to its option: ``--target
    -0.5,0.25,0.1`` becomes ``--target=-0.5,0.25,0.1``.

    argparse reads an argument that starts with "-" as an option unless it is a plain negative
    number ("-1", "-0.5"), so ``--start -1,0`` or ``--noise-std -1e-3`` would fail with "expected
    one argument". Here a number or comma list of numbers after a long option written without
    "=" is that option's value, for every option that takes numbers (nothing else in the command
    line is a number that starts with "-"). A flag given one is then told it takes no value.
    """
    out: list[str] = []
    for token in argv:
        previous = out[-1] if out else ""
        if (
            previous.startswith("--")
            and previous != "--"
            and "=" not in previous
            and _NEGATIVE_VALUE.match(token)
            and _NUMBER_LIST.match(token)
        ):
            out[-1] = f"{previous}={token}"
        else:
            out.append(token)
    return out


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
    if "resolution" in inspect.signature(cls.__init__).parameters:
        world.add_argument(
            "--resolution",
            type=_positive_float,
            default=None,
            help="the kinematic controller's collision-checking resolution: the largest joint-space distance "
            "between two checked substeps of a step, radians (default 0.02)",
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
        default="control",
        help="the reward model: control (the default: gamma 0.98, hazard below every path's return, envelope "
        "regressor: a V the closed-loop policy follows to the goal) or paper (the paper's: gamma 0.9, -1 per "
        "step, +100 goal, -30 hazard; its greedy policy need not reach the goal); see rrtpi_mj.mdp",
    )
    world.add_argument(
        "--policy-starts",
        type=_non_negative_int,
        default=None,
        help="also roll the policy out from this many random starts and record its reach rate and length ratio "
        "in metrics.json (default 20 with --mdp control, the default; 0 with --mdp paper)",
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
    render.add_argument(
        "--execution",
        action="store_true",
        help="replay the run's execution (its timed trajectory tracked by the servos in MuJoCo physics) in real "
        "time instead of the plan",
    )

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
    from rrtpi_mj.commands.experiment import compare, reproduce
    from rrtpi_mj.errors import ConfigurationError

    common = {
        "runs": args.runs,
        "methods": args.methods.split(","),
        "robot": args.robot,
        "preset": args.preset,
        "controller": args.controller,
        "noise_levels": args.noise_std,
        "batch": args.batch,
        "backend": args.backend,
        "workers": args.workers,
        "address": args.address,
        "out": args.out,
        "progress": not args.quiet,
    }
    if args.command == "reproduce":
        outcome = reproduce(total=args.total, **common)
    else:
        try:
            budgets = [int(b) for b in args.budgets.split(",") if b.strip()]
        except ValueError:
            raise ConfigurationError(f"--budgets must be integers separated by commas, got {args.budgets!r}") from None
        outcome = compare(budgets=budgets, **common)
    print(outcome.table)
    print(f"wrote {outcome.directory}/ (results.jsonl, summary.md, summary.csv, plot.png) in {outcome.seconds:.0f} s")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from rrtpi_mj.commands.figures import make_figures
    from rrtpi_mj.viz.figures import FIGURE_NOTES

    started = time.perf_counter()
    make_figures(
        args.out,
        seed=args.seed,
        controller=args.controller,
        quick=args.quick,
        report=lambda path: print(f"wrote {path} ({time.perf_counter() - started:.1f} s)"),
    )
    notes = Path(args.out) / FIGURE_NOTES
    print(f"wrote {notes}: what each figure shows")
    print(notes.read_text(), end="")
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
    run_dir: Path,
    out: Path | None,
    fps: int,
    size: str,
    speed: float | None,
    quiet: bool,
    strip: Path | None = None,
    execution: bool = False,
) -> int:
    from rrtpi_mj.commands.render import describe, render_run

    stats = render_run(
        run_dir, out, fps=fps, size=size, speed=speed, progress=not quiet, strip=strip, execution=execution
    )
    print(describe(stats))
    return 0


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
        raise CheckpointError(
            f"{run_dir}/checkpoint/run.json has no valid argv (command line); the file is corrupt, or the run was "
            "started from Python without one (resume it with rrtpi_mj.commands.run.run_robot(..., resume=True))"
        )
    try:
        resumed = build_parser().parse_args(attach_negative_values(saved_argv))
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


def _robot_spec(args: argparse.Namespace, layout: dict[str, Any] | None) -> Any:
    """The robot of ``rrtpi-mj run ROBOT``: its preset, the options given and the layout."""
    from rrtpi_mj.commands.run import RobotSpec
    from rrtpi_mj.domains import robot_class

    options: dict[str, Any] = {"controller": args.controller}
    for option in ("step", "horizon", "resolution"):
        if getattr(args, option, None) is not None:
            options[option] = getattr(args, option)
    if args.noise_std:
        options["noise_std"] = args.noise_std
    if getattr(args, "mdp", "control") != "control":  # the default MDP is the robot's own default
        options["mdp"] = args.mdp
    options.update(robot_class(args.robot).cli_overrides(args))
    source = None if args.layout is None else str(args.layout)
    return RobotSpec(args.robot, args.preset, options, layout, source)


def _run_options(args: argparse.Namespace) -> Any:
    from rrtpi_mj.commands.run import RunOptions

    return RunOptions(
        iterations=args.iterations,
        samples=args.samples,
        particles=args.particles,
        seed=args.seed,
        best=args.best,
        terminal_nearest=args.terminal_nearest,
        pdf="paper" if args.paper_sampling else "regularized",
        batch=args.batch,
        goal_bias=args.goal_bias,
        tolerance=args.tolerance,
        max_fpe_iterations=args.max_fpe_iterations,
        policy_starts=getattr(args, "policy_starts", None),
        figures=not args.no_figures,
    )


def _run_robot(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from rrtpi_mj.checkpoint import CHECKPOINT
    from rrtpi_mj.commands.run import ProgressBar, StoppedRun, check_resumable, report, run_robot
    from rrtpi_mj.run_directory import check_output_dir

    resume = args.resume is not None
    layout = None
    if resume:
        if not check_resumable(args.resume):
            return _finished_run(args, argv)
        # The directory the run will be written to: refused now, not after the work, if it
        # is the current directory or one above it.
        args.resume = check_output_dir(args.resume, force=True)
        args, argv, saved = _resumed_args(args, argv)
        layout = saved.info.get("layout")  # the run's own copy, whatever the file says now
    elif args.layout is not None:
        from rrtpi_mj.layout import read_layout

        layout = read_layout(args.layout)
    name = args.robot
    bar = ProgressBar(args.iterations, args.samples, enabled=not args.quiet)
    stopped: list[StoppedRun] = []

    def on_stop(stop: StoppedRun) -> None:
        bar.close()
        stopped.append(stop)
        aside = ""
        if stop.kept_aside is not None:
            aside = f"\nThe earlier run's files are kept in {stop.kept_aside} until this one finishes."
        saved_note = f"iterations 1-{stop.done} are saved in {stop.directory / CHECKPOINT}"
        if isinstance(stop.error, KeyboardInterrupt):
            if stop.restored:
                print(
                    f"\nrrtpi-mj: interrupted before an iteration finished; {stop.directory} holds the earlier run",
                    file=sys.stderr,
                )
                return
            kept = saved_note if stop.done else "no iteration had finished"
            print(
                f"\nrrtpi-mj: interrupted in iteration {stop.done + 1} of {stop.iterations}; {kept}.\n"
                f"Resume with: rrtpi-mj run {name} --resume {shlex.quote(str(stop.directory))}{aside}",
                file=sys.stderr,
            )
        elif not stop.restored and isinstance(stop.error, RRTPIError):
            note = saved_note if stop.done else "no iteration had finished"
            print(f"rrtpi-mj: the run stopped in iteration {stop.done + 1}: {note}.{aside}", file=sys.stderr)

    try:
        outcome = run_robot(
            _robot_spec(args, layout),
            _run_options(args),
            args.out,
            force=args.force,
            resume=resume,
            argv=argv,
            progress=bar,
            notify=lambda line: print(line, flush=True),
            on_stop=on_stop,
            plan_progress=bar.plan,
        )
    except KeyboardInterrupt:
        if stopped:  # in RRTPI's iterations: on_stop said what was saved and how to resume
            return 130
        raise
    finally:
        bar.close()
    report(outcome, sys.stdout)
    others = outcome.others
    print(
        f"wrote {outcome.directory}/"
        + (f" (left alone there, not written by rrtpi-mj: {', '.join(others)})" if others else "")
    )
    if args.video:
        return _render(outcome.directory, None, 30, "640x480", None, args.quiet)
    return 0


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
    argv = attach_negative_values(sys.argv[1:] if argv is None else argv)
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
            return _render(
                args.run_dir, args.out, args.fps, args.size, args.speed, args.quiet, args.strip, args.execution
            )
    except RRTPIError as exc:
        print(f"rrtpi-mj: error: {getattr(exc, 'cli', None) or exc}", file=sys.stderr)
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
