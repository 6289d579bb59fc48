"""The ``run`` command: RRTPI on a registered robot, written to a checkpointed, resumable run directory."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.rrtpi import DEFAULT_BEST

if TYPE_CHECKING:
    from rrtpi_mj.domains.execution import Execution
    from rrtpi_mj.domains.robot import Robot
    from rrtpi_mj.plan import Plan
    from rrtpi_mj.policy import Rollout
    from rrtpi_mj.rrtpi import Result
    from rrtpi_mj.trajectory import Trajectory

__all__ = [
    "RANDOM_START_CELLS",
    "ProgressBar",
    "RobotSpec",
    "RunOptions",
    "RunOutcome",
    "StoppedRun",
    "check_resumable",
    "default_run_dir",
    "policy_from_random_starts",
    "report",
    "run_robot",
    "timed_plan",
]

#: the lattice of an arm's certified optimum from each random start (see policy_from_random_starts)
RANDOM_START_CELLS = 128
#: random starts a run on the control MDP evaluates its closed-loop policy from, unless told
DEFAULT_POLICY_STARTS = 20


@dataclass(frozen=True)
class RobotSpec:
    """Which robot a run plans for, by name, so that a checkpoint can rebuild it.

    Attributes:
        name: a registered robot (a key of ``rrtpi_mj.domains.ROBOTS``).
        preset: one of its presets; None: the robot's ``DEFAULT_PRESET``.
        options: constructor arguments that replace the preset's (``controller``, ``step``,
            ``horizon``, ``noise_std``, ``mdp``, a robot's own options).
        layout: a layout (start, bounds, goal, hazards; ``rrtpi_mj.layout``) that replaces the
            preset's, or None. It is saved in the checkpoint, so a resumed run uses this copy.
        layout_source: where the layout came from (its file), named in error messages,
            metrics.json and the default run directory's name.
    """

    name: str
    preset: str | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    layout: Mapping[str, Any] | None = None
    layout_source: str | None = None

    @property
    def preset_name(self) -> str:
        """The preset, the robot's default where ``preset`` is None.

        Raises:
            ConfigurationError: ``name`` is not a registered robot.
        """
        from rrtpi_mj.domains import robot_class

        return self.preset if self.preset is not None else robot_class(self.name).DEFAULT_PRESET

    @property
    def own_model(self) -> str | None:
        """The name of a model of your own that replaces the preset's robot (the robot's
        ``run_label``: ``--model arms/myarm.xml`` gives "myarm"), or None.

        Raises:
            ConfigurationError: ``name`` is not a registered robot.
        """
        from rrtpi_mj.domains import robot_class

        label = getattr(robot_class(self.name), "run_label", None)
        return label(self.options) if callable(label) else None

    @property
    def label(self) -> str:
        """What the run is named after: the layout file's stem, else your own model's name
        (``own_model``), else the preset.

        Raises:
            ConfigurationError: ``name`` is not a registered robot.
        """
        if self.layout is not None:
            return Path(str(self.layout_source or "layout")).stem
        return self.own_model or self.preset_name

    def build(self) -> Any:
        """The Robot: the preset with ``options``, then the layout's fields in place of the preset's.

        Raises:
            ConfigurationError: an unknown robot, preset or option, a bad option value (checked
                before the layout), or a malformed layout (the message names ``layout_source``).
        """
        from rrtpi_mj.domains import robot_class

        cls = robot_class(self.name)
        world = cls.preset(self.preset_name, **self.options)  # the options' own errors, before the layout's
        if self.layout is None:
            return world
        from rrtpi_mj.layout import robot_from_layout

        where = self.layout_source if self.layout_source is not None else "layout"
        return robot_from_layout(cls, self.layout, preset=self.preset_name, where=where, **self.options)


@dataclass(frozen=True)
class RunOptions:
    """RRTPI's settings for a run and what the run directory records.

    Attributes:
        iterations: RRTPI iterations (a tree and a V each), >= 1.
        samples: nodes added to each tree, >= 1.
        particles: particles approximating g proportional to V, >= 1.
        seed: the seed of every random choice.
        best: the best-node rule (``rrtpi_mj.rrtpi.BEST_LEAF_RULES``).
        terminal_nearest: ``"live"`` or ``"skip"`` (``rrtpi_mj.rrst.TERMINAL_NEAREST``).
        pdf: ``"regularized"`` (kernel jitter on the particles) or ``"paper"``.
        batch: extensions per tree-growing round, or ``"auto"``.
        goal_bias: fraction of samples drawn from goal states; None: the robot's.
        tolerance: FPE's stopping tolerance.
        max_fpe_iterations: FPE's cap on regressions per iteration; None: the MDP's.
        policy_starts: random starts the closed-loop policy is evaluated from (recorded in
            metrics.json's ``policy``); None: DEFAULT_POLICY_STARTS (20) with the control MDP,
            else 0.
        figures: also write the PNG plots.
    """

    iterations: int = 5
    samples: int = 3000
    particles: int = 20000
    seed: int = 0
    best: str = DEFAULT_BEST
    terminal_nearest: str = "live"
    pdf: str = "regularized"
    batch: int | str = "auto"
    goal_bias: float | None = None
    tolerance: float = 1e-3
    max_fpe_iterations: int | None = None
    policy_starts: int | None = None
    figures: bool = True

    def rrtpi(self, world: Any) -> Any:
        """An ``rrtpi_mj.rrtpi.RRTPI`` on ``world`` with these settings.

        Raises:
            ConfigurationError: a setting out of range (RRTPI's own message).
        """
        from rrtpi_mj.rrtpi import RRTPI

        return RRTPI(
            world,
            samples=self.samples,
            seed=self.seed,
            particles=self.particles,
            tolerance=self.tolerance,
            max_fpe_iterations=self.max_fpe_iterations,
            terminal_nearest=self.terminal_nearest,
            batch=self.batch,
            best=self.best,
            pdf=self.pdf,
            goal_bias=self.goal_bias,
        )


@dataclass(frozen=True)
class RunOutcome:
    """What ``run_robot`` computed and wrote.

    Attributes:
        directory: the run directory (absolute).
        spec, options: what was run.
        robot: the Robot built from ``spec``.
        result: ``rrtpi_mj.rrtpi.Result`` of all iterations (resumed ones included).
        rollout: the closed-loop greedy policy's rollout from the start (``result.rollout``).
        plan: the best tree path shortened by real controller motions (``result.plan``).
        optimum: the optimal path's length where one is known (``run_directory.optimal_length``), else None.
        policy: the policy evaluated from random starts (metrics.json's ``policy``), or None.
        wall_seconds: seconds spent in RRTPI's iterations in this call.
        resumed_after: iterations read back from the checkpoint (0: a fresh run).
        metrics: metrics.json as written.
        files: the entries rrtpi_mj wrote in ``directory`` (its manifest), sorted.
        others: entries of ``directory`` it did not write and left alone, sorted.
        trajectory: the plan timed under the robot's default limits (``plan.trajectory()``), or
            None where none could be made (metrics.json's ``trajectory.error`` says why).
        execution: the trajectory executed by the robot's servos (``robot.execute``), or None.
    """

    directory: Path
    spec: RobotSpec
    options: RunOptions
    robot: Robot
    result: Result
    rollout: Rollout
    plan: Plan
    optimum: float | None
    policy: dict[str, Any] | None
    wall_seconds: float
    resumed_after: int
    metrics: dict[str, Any]
    files: tuple[Path, ...]
    others: tuple[str, ...]
    trajectory: Trajectory | None = None
    execution: Execution | None = None


@dataclass(frozen=True)
class StoppedRun:
    """Where a run stood when an exception (or Ctrl-C) stopped its iterations; given to ``on_stop``.

    Attributes:
        directory: the run directory.
        iterations: the iterations asked for.
        done: the iterations finished and saved in ``directory/checkpoint`` (resumed ones included).
        restored: the earlier run that ``force`` was replacing is back in ``directory``
            (the new run had saved no iteration).
        kept_aside: where the earlier run's files wait until this run finishes, or None.
        error: the exception, re-raised after ``on_stop`` returns.
    """

    directory: Path
    iterations: int
    done: int
    restored: bool
    kept_aside: Path | None
    error: BaseException


def default_run_dir(spec: RobotSpec, seed: int) -> Path:
    """``runs/<robot>-<label>-<controller>[-paper]-seed<seed>``, the label the preset, the layout
    file's stem or your own model's (``RobotSpec.label``: ``run mjcf --model myarm.xml`` writes
    ``runs/mjcf-myarm-pd-seed0``); ``-paper`` for a run on the paper's MDP.

    Raises:
        ConfigurationError: ``spec.name`` is not a registered robot.
    """
    from rrtpi_mj.domains import robot_class

    controller = spec.options.get("controller") or robot_class(spec.name).CONTROLLERS[0]
    mdp = spec.options.get("mdp")
    suffix = f"-{mdp}" if mdp not in (None, "control") else ""  # the default MDP is not named
    return Path("runs") / f"{spec.name}-{spec.label}-{controller}{suffix}-seed{seed}"


def check_resumable(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds an interrupted run to resume (True) or a finished one (False).

    Raises:
        ConfigurationError: no such directory.
        CheckpointError: it holds no ``checkpoint/run.json``, so it is no run at all.
    """
    from rrtpi_mj.checkpoint import CHECKPOINT, CheckpointError

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigurationError(f"--resume {run_dir}: no such run directory")
    if not (run_dir / CHECKPOINT / "run.json").is_file():
        raise CheckpointError(f"--resume {run_dir}: it holds no checkpoint/run.json, so it is not a run to resume")
    return not (run_dir / "metrics.json").is_file()


def run_robot(
    spec: RobotSpec,
    options: RunOptions | None = None,
    out: str | Path | None = None,
    *,
    force: bool = False,
    resume: bool = False,
    argv: Sequence[str] | None = None,
    progress: Callable[[Any], None] | None = None,
    notify: Callable[[str], None] | None = None,
    on_stop: Callable[[StoppedRun], None] | None = None,
    plan_progress: Callable[[Any], None] | None = None,
) -> RunOutcome:
    """Run RRTPI on ``spec``'s robot and write the run directory ``out``, saving each finished iteration.

    A fresh run refuses a non-empty ``out`` unless ``force``; with ``force`` only what an
    earlier run wrote there (its manifest) is replaced, and an earlier finished run's files are
    kept aside until the new run is written (put back if it stops before its first iteration
    is saved). ``resume`` continues the interrupted run in ``out`` from its last saved
    iteration; ``spec`` and ``options`` must be those it was started with. The directory is
    locked while the run writes it.

    Args:
        spec: the robot.
        options: RRTPI's settings (default ``RunOptions()``).
        out: the run directory; None: ``default_run_dir(spec, options.seed)``.
        force: replace the run in a non-empty ``out``.
        resume: continue the interrupted run in ``out`` (required then).
        argv: the ``rrtpi-mj`` arguments of this run (``["run", ROBOT, ...]``), saved in the
            checkpoint so that ``rrtpi-mj run ROBOT --resume`` can continue it, and recorded as
            metrics.json's ``command``. None: neither (the run resumes only from Python).
        progress: receives RRTPI's ``Progress`` events (e.g. a ``ProgressBar``).
        notify: receives one line before the iterations start when a run is resumed.
        on_stop: called with a ``StoppedRun`` when an exception (KeyboardInterrupt included)
            stops the iterations, after ``out`` is left consistent; the exception then propagates.
        plan_progress: receives the plan's ``rrtpi_mj.plan.PlanProgress`` events (e.g.
            ``ProgressBar.plan``).

    Returns:
        The outcome: the Result, its rollout and plan, metrics.json and the files written.

    Raises:
        ConfigurationError: a bad robot, option or layout; ``resume`` without ``out``, or of a
            finished run.
        OutputDirectoryError: ``out`` may not be written (``run_directory.check_output_dir``).
        CheckpointError: another process holds ``out``'s lock; the checkpoint is corrupt or was
            started with other settings.
        RRTPIError: RRTPI itself failed (e.g. ``RRSTStalledError``).
    """
    from rrtpi_mj.checkpoint import read_checkpoint, run_lock
    from rrtpi_mj.run_directory import check_output_dir

    options = RunOptions() if options is None else options
    with contextlib.ExitStack() as stack:
        saved = None
        if resume:
            if out is None:
                raise ConfigurationError("resume=True needs the run directory to resume (out)")
            if not check_resumable(out):
                raise ConfigurationError(f"{out} holds a finished run: there is nothing to resume")
            out = check_output_dir(out, force=True)
            stack.enter_context(run_lock(out))
            saved = read_checkpoint(out)
        return _run_locked(spec, options, out, force, saved, argv, progress, notify, on_stop, stack, plan_progress)


def _run_locked(
    spec: RobotSpec,
    options: RunOptions,
    out_arg: str | Path | None,
    force: bool,
    saved: Any,
    argv: Sequence[str] | None,
    progress: Callable[[Any], None] | None,
    notify: Callable[[str], None] | None,
    on_stop: Callable[[StoppedRun], None] | None,
    stack: contextlib.ExitStack,
    plan_progress: Callable[[Any], None] | None = None,
) -> RunOutcome:
    from rrtpi_mj.checkpoint import (
        CHECKPOINT,
        CheckpointError,
        restore_result,
        run_lock,
        save_iteration,
        start_checkpoint,
    )
    from rrtpi_mj.manifest import read_manifest, remove_entries, remove_entry, unrecorded
    from rrtpi_mj.run_directory import check_output_dir, optimal_length, write_run

    out = Path(out_arg) if out_arg is not None else default_run_dir(spec, options.seed)
    if saved is None:
        out = check_output_dir(out, force=force)
    # force keeps the files of an earlier finished run here until the new one is complete.
    replaced = out.parent / f".{out.name}.replaced"
    moved_aside = False
    world = spec.build()
    rrtpi = options.rrtpi(world)
    config = {**rrtpi.config(), "iterations": options.iterations}
    resume = None
    if saved is not None:
        if saved.info.get("config") != config:
            raise CheckpointError(
                f"{out} was started with other settings than this version of rrtpi_mj gives the same command "
                "(its checkpoint/run.json config differs); it cannot be resumed exactly: start it again"
            )
        resume = restore_result(rrtpi, saved, options.iterations)
        if notify is not None:
            notify(f"resuming {out}: iterations 1-{len(resume.trees)} of {options.iterations} are done")
    else:
        if out.exists() and force:
            stack.enter_context(run_lock(out))  # refused while another process writes it
            # Only what the earlier run wrote (its manifest) goes; the user's files stay.
            if (out / "metrics.json").is_file():
                # The earlier finished run's files are kept aside until this one is written.
                shutil.rmtree(replaced, ignore_errors=True)
                remove_entries(out, into=replaced)
                moved_aside = True
            else:  # an interrupted run: what it had finished is given up (force)
                remove_entries(out)
        stack.enter_context(run_lock(out))
        info: dict[str, Any] = {"robot": spec.name}
        if argv is not None:
            info["argv"] = list(argv)
        info["config"] = config
        if spec.layout is not None:
            info["layout"] = dict(spec.layout)
        start_checkpoint(out, info)
    done = 0 if resume is None else len(resume.trees)

    def save(result: Any) -> None:
        nonlocal done
        save_iteration(out, result)
        done = len(result.trees)

    def put_back() -> bool:
        """Before any new iteration is saved, a stopped force run restores the earlier one."""
        if moved_aside and done == 0 and replaced.is_dir():
            remove_entries(out)  # what the new run wrote
            for entry in replaced.iterdir():
                if (out / entry.name).exists():
                    remove_entry(out / entry.name)  # e.g. the new run's lock folder
                os.replace(entry, out / entry.name)
            replaced.rmdir()
            return True
        return False

    started = time.perf_counter()
    try:
        result = rrtpi.run(options.iterations, callback=progress, resume=resume, on_iteration=save)
    except BaseException as exc:
        restored = put_back()
        if on_stop is not None:
            aside = replaced if replaced.is_dir() else None
            on_stop(StoppedRun(out, options.iterations, done, restored, aside, exc))
        raise
    wall = time.perf_counter() - started
    rollout = result.rollout(seed=options.seed)
    # the plan starts from this rollout too (where it reaches the goal) when it plans in the
    # last tree, whose V the rollout followed; in another tree, from that tree's own rollout
    last = result.plan_iteration() == len(result.trees) - 1
    plan = result.plan(seed=options.seed, progress=plan_progress, policy=rollout if last else True)
    trajectory, execution, why_not = timed_plan(world, plan)
    own = spec.own_model
    # your own model replaces the preset's robot whole: no preset is left to name
    extra: dict[str, Any] = {"robot": spec.name, "preset": None if own else spec.preset_name, "label": spec.label}
    if own:
        extra["model"] = own
    if argv is not None:
        extra["command"] = shlex.join(["rrtpi-mj", *argv])
    extra["wall_seconds"] = wall
    if spec.layout is not None:
        extra["layout"] = spec.layout_source if spec.layout_source is not None else dict(spec.layout)
    optimum = optimal_length(world)
    if saved is not None:
        extra["resumed_after_iteration"] = len(saved.trees)
    policy_starts = options.policy_starts
    if policy_starts is None:
        policy_starts = DEFAULT_POLICY_STARTS if world.mdp.name == "control" else 0
    if policy_starts:
        extra["policy"] = policy_from_random_starts(result, world, policy_starts, options.seed)
    write_run(
        result,
        out,
        force=True,
        figures=options.figures,
        extra=extra,
        rollout=rollout,
        optimum=optimum,
        keep=(CHECKPOINT,),
        plan=plan,
        trajectory=trajectory,
        execution=execution,
        trajectory_error=why_not,
    )
    shutil.rmtree(replaced, ignore_errors=True)  # the earlier run (force) is now replaced
    return RunOutcome(
        directory=out,
        spec=spec,
        options=options,
        robot=world,
        result=result,
        rollout=rollout,
        plan=plan,
        optimum=optimum,
        policy=extra.get("policy"),
        wall_seconds=wall,
        resumed_after=0 if saved is None else len(saved.trees),
        metrics=json.loads((out / "metrics.json").read_text()),
        files=tuple(out / name for name in sorted(read_manifest(out))),
        others=tuple(unrecorded(out)),
        trajectory=trajectory,
        execution=execution,
    )


def _plan_source(plan: Any, trees: int) -> str:
    """Which tree path a plan started from, in words (the last tree's, or an earlier one's)."""
    i = getattr(plan, "tree_iteration", -1)
    if i < 0 or i == trees - 1:
        return "the tree path"
    return f"the tree path of iteration {i + 1} (the last tree holds no goal node)"


def timed_plan(world: Any, plan: Any) -> tuple[Any, Any, str | None]:
    """The plan timed under the robot's default limits and executed by its servos.

    Returns:
        (trajectory, execution, None), or (None, None, why) where no trajectory can be made (a
        robot without limits, a ``TrajectoryError``) or the robot cannot execute one (no
        position servos): the run goes on, and metrics.json says why. A plan of the start alone
        is one sample at rest, and its execution holds the start.
    """
    from rrtpi_mj.errors import TrajectoryError

    try:
        trajectory = plan.trajectory()
    except (TrajectoryError, ConfigurationError) as exc:
        return None, None, str(exc)
    execute = getattr(world, "execute", None)
    if execute is None:
        return trajectory, None, None
    try:
        return trajectory, execute(trajectory), None
    except ConfigurationError as exc:  # e.g. a ModelError: no position servo to execute with
        return trajectory, None, f"no execution: {exc}"


def policy_from_random_starts(result: Any, world: Any, n: int, seed: int) -> dict[str, Any]:
    """The closed-loop policy evaluated from ``n`` random starts (``rrtpi_mj.policy.evaluate_policy``).

    Args:
        result: the run's ``Result``.
        world: its robot.
        n: how many starts, drawn outside every terminal region from the generator ``[seed, 13]``.
        seed: the seed of the starts and of the rollouts.

    Returns:
        ``{"seed": seed, **PolicyEvaluation.to_dict()}``: reach rate and the length ratio to the
        optimum from each start (an arm's optimum on a ``RANDOM_START_CELLS`` lattice).

    Raises:
        ConfigurationError: fewer than ``n`` non-terminal starts could be drawn.
    """
    import numpy as np

    from rrtpi_mj.policy import evaluate_policy, random_starts
    from rrtpi_mj.run_directory import optimal_length

    def optimum(start: Any) -> float | None:
        # A coarser lattice (still an upper bound on the optimum) keeps many starts affordable.
        return optimal_length(world.with_options(start=tuple(start.tolist())), cells=RANDOM_START_CELLS)

    starts = random_starts(world, n, np.random.default_rng([seed, 13]))
    return {"seed": seed, **evaluate_policy(result.policy(), starts, seed=seed, optimum=optimum).to_dict()}


class ProgressBar:
    """A tqdm bar over all the nodes of all iterations, fed by RRTPI's ``Progress`` events.

    Args:
        iterations: the run's iterations.
        samples: nodes per tree.
        enabled: False: never shown; True: shown on a terminal, silent when stderr is a file or a pipe.
    """

    def __init__(self, iterations: int, samples: int, enabled: bool = True) -> None:
        from tqdm.auto import tqdm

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
        """Advance the bar to ``event`` (an ``rrtpi_mj.rrtpi.Progress``)."""
        if event.phase == "rrst":
            if event.iteration != self.iteration:
                self.iteration = event.iteration
                self.bar.set_description(f"iteration {event.iteration}/{event.iterations}", refresh=False)
            self.bar.update((event.iteration - 1) * self.samples + event.done - self.bar.n)
        else:
            self.bar.set_postfix_str(f"last FPE: {event.done} regressions", refresh=False)

    def plan(self, event: Any) -> None:
        """Show the plan's progress (an ``rrtpi_mj.plan.PlanProgress``) on the finished bar: its
        rounds, extensions and best length so far."""
        if self.bar.disable:
            return
        if self.bar.desc != "plan":
            self.bar.set_description("plan", refresh=False)
        where = "" if event.reached else ", not in the goal yet"
        self.bar.set_postfix_str(
            f"{event.rounds} rounds, {event.extensions} extensions, best {event.length:.4g}{where}", refresh=True
        )

    def close(self) -> None:
        """Close the bar (idempotent)."""
        self.bar.close()


def _sig(x: float) -> str:
    """A number to 4 significant digits."""
    return f"{x:#.4g}"


def _limits_text(trajectory: Any, unit: str) -> str:
    """The limits a trajectory was timed under, e.g. '1 rad/s, 2 rad/s^2' or per-joint ranges."""

    def one(values: Any, per: str) -> str:
        lo, hi = float(min(values)), float(max(values))
        return f"{lo:.3g} {unit}/{per}" if lo == hi else f"{lo:.3g}-{hi:.3g} {unit}/{per}"

    return f"at most {one(trajectory.max_velocity, 's')}, {one(trajectory.max_acceleration, 's^2')}"


def report(outcome: RunOutcome, stream: TextIO) -> None:
    """Write what a person reads after a run to ``stream``: the iterations, the best tree path,
    the plan and the closed-loop policy, with units and the ratio to the optimum."""
    world, result, rollout, plan = outcome.robot, outcome.result, outcome.rollout, outcome.plan
    spec, options, optimum, policy = outcome.spec, outcome.options, outcome.optimum, outcome.policy
    unit = world.state_unit
    joint = " in joint space" if world.workspace_names else ""
    controller = world.controller_name

    def say(line: str) -> None:
        print(line, file=stream)

    def length(x: float) -> str:
        ratio = f" ({x / optimum:.3f} x the optimum {_sig(optimum)} {unit})" if optimum else ""
        return f"{_sig(x)} {unit}{joint}{ratio}"

    where = spec.label if spec.layout is None else f"layout {spec.layout_source}"
    say(
        f"{spec.name}/{where}, {controller} controller, {world.mdp.name} MDP, {options.iterations} x "
        f"{options.samples} samples, seed {options.seed}"
    )
    head = f"path ({unit})"
    w = len(head)
    say(f"{'iter':>4} {'nodes':>7} {'goal nodes':>10} {'FPE its':>7} {'FPE stop':>9} {'seconds':>8} {head:>{w}}  goal")
    for h in result.history:
        say(
            f"{h.iteration:>4} {h.tree_size:>7} {h.goal_nodes:>10} {h.fpe_iterations:>7} {h.fpe_stopped:>9} "
            f"{h.seconds:>8.2f} {_sig(h.best_path_length):>{w}}  {'yes' if h.reached_goal else 'no'}"
        )
    say(
        f"best tree path ({options.best}): length {length(result.path_length())}, "
        f"{'reaches' if result.reached_goal else 'does not reach'} the goal; {outcome.wall_seconds:.1f} s"
    )
    if joint:
        import numpy as np

        tip = world.workspace(result.best_path())
        tip_length = float(np.linalg.norm(np.diff(tip, axis=0), axis=1).sum())
        say(f"  its fingertip moves {_sig(tip_length)} {world.workspace_unit} (straight between nodes)")
    if plan is not None:
        say(
            f"plan ({_plan_source(plan, len(result.trees))} shortened by the {controller} controller's own motions): "
            f"length "
            f"{length(plan.length)}, {'reaches' if plan.reached_goal else 'does not reach'} the goal; "
            f"{plan.shortcuts_accepted + plan.goal_moves_accepted} of "
            f"{plan.shortcuts_tried + plan.goal_moves_tried} candidates accepted, {plan.seconds:.1f} s"
        )
    trajectory, execution = outcome.trajectory, outcome.execution
    if trajectory is not None:
        say(
            f"trajectory (TOPP-RA along the plan's motions, {_limits_text(trajectory, unit)}): "
            f"{trajectory.duration:.2f} s, {len(trajectory.times)} samples every {trajectory.dt:g} s, "
            f"within {_sig(trajectory.deviation)} {unit} of the plan, every sample checked"
        )
    else:
        why = outcome.metrics.get("trajectory", {}).get("error") if outcome.metrics else None
        if why:
            say(f"trajectory: none ({why})")
    if execution is not None:
        reached = "reaches the goal" if execution.reached_goal else "does not reach the goal"
        say(
            f"execution by the servos in MuJoCo physics: {reached} after {execution.duration:.2f} s, "
            f"tracking error {_sig(execution.tracking_error)} {unit} (max over joints and time)"
        )
    say(
        f"closed-loop policy on V: length {length(rollout.length)}, "
        f"{'reaches' if rollout.reached_goal else 'does not reach'} the goal ({rollout.stopped}, {rollout.steps} steps)"
    )
    if policy is not None:
        mean = policy["mean_ratio_to_optimum"]
        say(
            f"closed-loop policy from {policy['starts']} random starts: reaches the goal from "
            f"{100 * policy['reach_rate']:.0f}%" + (f", {mean:.3f} x the optimum from each start" if mean else "")
        )
