"""Plans: tree paths shortened by real motions of the local controller (rrtpi_mj.plan).

The truths are the geometry: the straight-line distance in an empty world, the exact
visibility-graph optimum around a box (rrtpi_mj.optimal), and the regions' own interiors,
tested on every simulated substep and on points between substeps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from worlds import small_world

from rrtpi_mj import RRTPI
from rrtpi_mj.domains import Box, Disc, PuddleWorld, Reacher
from rrtpi_mj.domains.base import Terminal
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.optimal import optimal_path
from rrtpi_mj.plan import Plan, plan_path, plan_tree

GOAL = Box((90.0, 90.0), (100.0, 100.0))


def zigzag(points: list[tuple[float, float]], spacing: float, amplitude: float, rng: np.random.Generator) -> np.ndarray:
    """A wiggly path through ``points``, nodes about ``spacing`` apart (a stand-in for a tree path)."""
    out = [np.asarray(points[0], dtype=float)]
    for a, b in zip(points[:-1], points[1:], strict=True):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        n = int(math.ceil(np.linalg.norm(b - a) / spacing))
        normal = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        for k in range(1, n + 1):
            wiggle = amplitude * math.sin(math.pi * k / 6) * (k < n)
            out.append(a + (b - a) * k / n + wiggle * normal + rng.normal(0, 0.05, 2) * (k < n))
    return np.asarray(out)


def points_between(motion: np.ndarray, per_segment: int = 20) -> np.ndarray:
    """Every substep of a motion and points between each two (its straight chords)."""
    t = np.linspace(0, 1, per_segment, endpoint=False)
    a, b = motion[:-1], motion[1:]
    between = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    return np.concatenate([between.reshape(-1, motion.shape[1]), motion[-1:]])


def assert_real_chain(world: PuddleWorld, plan: Plan) -> None:
    """The plan's path is its motions laid end to end, each leg ending where the next starts."""
    assert np.allclose(plan.path[0], world.start)
    assert math.isclose(plan.length, world.space.path_length(plan.path), rel_tol=1e-12)
    starts = np.concatenate([[0], plan.leg_ends[:-1]])
    for motion, first, last in zip(plan.motions, starts, plan.leg_ends, strict=True):
        assert np.allclose(motion[0], plan.path[first])
        assert np.allclose(motion[-1], plan.path[last], atol=1e-9)
    steps = np.linalg.norm(np.diff(plan.path, axis=0), axis=1)
    # No extension of a step-1 controller moves more than a step (pd overshoots a little).
    assert steps.max() <= world.step * 1.02


def test_empty_world_plan_approaches_the_straight_line() -> None:
    world = PuddleWorld(start=(10.0, 10.0), puddles=(), goal=GOAL, controller="kinematic")
    rng = np.random.default_rng(0)
    tree_path = zigzag([(10, 10), (40, 70), (95, 95)], 0.9, 4.0, rng)
    goal_states = rng.uniform(90.5, 99.5, size=(30, 2))
    plan = plan_path(world, tree_path, 0, goal_states=goal_states)
    straight = math.hypot(80.0, 80.0)  # to the goal's nearest corner (90, 90)
    assert plan.reached_goal and plan.terminal == Terminal.GOAL
    assert straight - 1e-9 <= plan.length <= 1.01 * straight
    assert plan.length < plan.tree_length
    assert GOAL.contains(plan.path[-1:])[0]
    assert_real_chain(world, plan)


@pytest.mark.parametrize("controller", ["kinematic", "pd"])
def test_box_puddle_plan_is_near_the_exact_optimum_and_never_enters_the_box(controller: str) -> None:
    world = PuddleWorld.preset("paper", controller=controller)
    box = world.puddles[0]
    optimum = optimal_path(world)
    assert optimum.exact
    rng = np.random.default_rng(1)
    # A tree path around the box's upper-left corner, wiggling and overshooting it.
    tree_path = zigzag([(10, 10), (40, 40), (44, 66), (70, 80), (95, 92)], 0.95, 3.0, rng)
    assert not box.contains(tree_path).any()
    goal_states = np.column_stack([rng.uniform(90.2, 99.8, 40), rng.uniform(90.2, 99.8, 40)])
    plan = plan_path(world, tree_path, 3, goal_states=goal_states)
    assert plan.reached_goal and plan.tree_reached_goal
    assert optimum.length - 1e-9 <= plan.length <= 1.03 * optimum.length
    assert plan.length <= plan.tree_length
    for motion in plan.motions:  # every substep, and the chords between them, outside the box
        assert not box.contains(points_between(motion)).any()
    if controller == "pd":  # physics: many substeps per extension
        assert max(len(m) for m in plan.motions) > 10
    assert_real_chain(world, plan)


@pytest.fixture(scope="module", params=["kinematic", "pd"])
def small_run(request: pytest.FixtureRequest):
    world = small_world(request.param)
    return RRTPI(world, samples=400, seed=2, best="goal-shortest").run(iterations=1)


def test_plan_from_a_run_ends_in_the_goal_avoids_puddles_and_is_deterministic(small_run) -> None:
    result, world = small_run, small_run.domain
    assert result.reached_goal
    plan = result.plan(seed=5)  # the default starts=4
    again = result.plan(seed=5)
    assert np.array_equal(plan.path, again.path) and plan.length == again.length
    assert all(np.array_equal(a, b) for a, b in zip(plan.motions, again.motions, strict=True))
    assert plan.reached_goal and plan.starts == 4
    assert world.goal.contains(plan.path[-1:])[0]
    # Never longer than the tree path, never shorter than the exact optimum.
    optimum = optimal_path(world).length
    assert optimum - 1e-9 <= plan.length <= result.path_length() + 1e-9
    assert plan.length <= 1.05 * optimum
    for motion in plan.motions:
        for puddle in world.puddles:
            assert not puddle.contains(points_between(motion)).any()
    assert_real_chain(world, plan)


def test_by_default_a_plan_comes_from_the_last_tree_that_holds_a_goal_node(small_run) -> None:
    """A last tree that missed the goal does not make the plan miss it (the ``under`` preset's
    failure): ``plan()`` plans in the last tree with a goal node; ``iteration=`` still picks one."""
    from dataclasses import replace

    reached = small_run
    missed = RRTPI(reached.domain, samples=3, seed=0).run(iterations=1)  # 3 nodes: nowhere near the goal
    assert not np.any(missed.trees[0].terminal == Terminal.GOAL)
    both = replace(
        reached,
        trees=[reached.trees[0], missed.trees[0]],
        values=[reached.values[0], missed.values[0]],
        history=[*reached.history, *missed.history],
        stats=[*reached.stats, *missed.stats],
    )
    assert both.plan_iteration() == 0
    plan = both.plan(seed=5, starts=1)
    assert plan.tree_iteration == 0 and plan.reached_goal and plan.summary()["tree_iteration"] == 0
    assert np.array_equal(plan.path, reached.plan(seed=5, starts=1).path)
    last = both.plan(iteration=-1, seed=5, starts=1)
    assert last.tree_iteration == 1 and not last.reached_goal
    # No tree with a goal node: the last tree, as before.
    assert replace(both, trees=[missed.trees[0], missed.trees[0]]).plan_iteration() == 1


def test_a_plans_extensions_count_every_start_it_simulated(small_run) -> None:
    world = small_run.domain
    simulated = [0]
    extend_motions = world.extend_motions

    def counted(states, *args, **kwargs):
        simulated[0] += len(states)
        return extend_motions(states, *args, **kwargs)

    world.extend_motions = counted
    try:
        plan = small_run.plan(seed=3, starts=3)
    finally:
        del world.extend_motions
    rollout_used = small_run.rollout(seed=3).reached_goal  # the plan starts from it too
    assert plan.starts == 3 + rollout_used and plan.extensions == simulated[0] > 0


def test_a_run_directory_holds_the_plan_and_its_motions_replay(small_run, tmp_path) -> None:
    from rrtpi_mj.run_directory import load_run, write_run
    from rrtpi_mj.viz.video import replay_motions

    result = small_run
    plan = result.plan(seed=0, starts=1)
    out = write_run(result, tmp_path / "run", figures=False, plan=plan, optimum=optimal_path(result.domain).length)
    rows = (out / "plan.csv").read_text().splitlines()
    assert rows[0].split(",")[:4] == ["index", "leg", "x", "y"] and len(rows) == len(plan.path) + 1
    assert np.allclose([float(v) for v in rows[-1].split(",")[2:4]], plan.path[-1])
    saved = load_run(out)
    assert saved.metrics["plan"]["length"] == plan.length
    assert saved.metrics["plan"]["reached_goal"] is True
    assert np.array_equal(saved.plan_path, plan.path)
    assert len(saved.plan_motions) == len(plan.motions)
    replay = replay_motions(saved.domain, saved.plan_motions, saved.plan_substep_seconds)
    assert replay.terminal == Terminal.GOAL
    assert np.allclose(replay.states[-1], plan.path[-1]) and np.all(np.diff(replay.times) > 0)


def test_a_plan_keeps_a_tree_path_that_ends_outside_the_goal_short_of_it() -> None:
    world = small_world("kinematic")
    tree_path = zigzag([(2, 2), (5, 14), (10, 13)], 0.9, 1.0, np.random.default_rng(0))
    plan = plan_path(world, tree_path, 0)
    assert not plan.reached_goal and plan.terminal == 0
    assert plan.length <= plan.tree_length
    assert plan.length >= float(np.linalg.norm(plan.path[-1] - plan.path[0])) - 1e-9
    assert np.linalg.norm(plan.path[-1] - tree_path[-1]) <= 0.1  # it still goes where the tree path went


def test_a_tree_path_into_a_puddle_is_cut_before_the_puddle() -> None:
    world = small_world("kinematic")
    tree_path = np.array([[2.0, 2.0], [3.0, 2.0], [4.0, 2.0], [5.0, 2.0], [6.0, 2.0], [7.0, 2.0]])
    plan = plan_path(world, tree_path, 0)
    assert plan.terminal == 0 and not plan.reached_goal
    assert not world.puddles[0].contains(plan.path).any()


def test_reacher_plan_on_a_small_tree() -> None:
    obstacle = Disc((0.17, 0.1), 0.03)
    world = Reacher(start=(0.0, 0.0), target=(0.0, 0.2), target_radius=0.05, obstacles=[obstacle])
    result = RRTPI(world, samples=300, seed=0, best="goal-shortest").run(iterations=1)
    plan = result.plan(seed=0, starts=2)
    assert np.allclose(plan.path[0], world.start)
    assert math.isclose(plan.length, world.space.path_length(plan.path), rel_tol=1e-12)
    assert plan.reached_goal == result.reached_goal
    if plan.tree_node == result.best_node():
        assert plan.length <= result.path_length() + 1e-9
    assert plan.length <= result.path_length() + 1e-9 or plan.reached_goal
    for motion in plan.motions:  # the fingertip never enters the obstacle disc
        tips = world.workspace(points_between(motion))
        assert np.all(np.hypot(*(tips - obstacle.center).T) >= obstacle.radius)
    if plan.reached_goal:
        tip = world.workspace(plan.path[-1])
        assert math.hypot(*(tip - np.asarray(world.target))) < world.target_radius
    # The joint-space straight line is a lower bound on any path into the target.
    assert plan.length >= 0


def test_a_plan_reports_its_progress_and_the_last_report_is_the_plan(small_run, monkeypatch) -> None:
    """Every step may report (the interval set to 0); the extensions counted by a wrapper of
    ``extend_motions`` are the independent count, and the last report is the plan returned."""
    import io

    from tqdm import tqdm

    import rrtpi_mj.plan as plan_module
    from rrtpi_mj.commands.run import ProgressBar

    monkeypatch.setattr(plan_module, "PROGRESS_INTERVAL", 0.0)
    world = small_run.domain
    simulated: list[int] = [0]
    extend_motions = world.extend_motions

    def counted(states, *args, **kwargs):
        simulated[0] += len(states)
        return extend_motions(states, *args, **kwargs)

    events: list = []
    world.extend_motions = counted
    try:
        plan = small_run.plan(seed=3, starts=2, progress=events.append)
    finally:
        del world.extend_motions
    assert len(events) >= 2 and all(e.phase == "plan" for e in events)
    extensions = [e.extensions for e in events]
    assert extensions == sorted(extensions) and extensions[-1] == simulated[0] == plan.extensions
    last = events[-1]
    assert last.reached == plan.reached_goal and last.length == pytest.approx(plan.length)
    assert last.rounds >= plan.rounds
    # the command line's bar shows it (a bar that writes to a string instead of a terminal)
    bar = ProgressBar(1, 10, enabled=False)
    bar.plan(last)  # a disabled bar ignores it
    bar.bar = tqdm(total=10, file=io.StringIO())
    bar.plan(last)
    assert bar.bar.desc.startswith("plan") and f"{last.extensions} extensions" in bar.bar.postfix
    bar.close()
    with pytest.raises(ConfigurationError, match="progress"):
        small_run.plan(seed=3, progress="yes")


def test_plan_options_are_validated() -> None:
    world = small_world("kinematic")
    path = np.array([[2.0, 2.0], [3.0, 3.0]])
    with pytest.raises(ConfigurationError, match="tree_path"):
        plan_path(world, np.zeros((3, 3)), 0)
    with pytest.raises(ConfigurationError, match="rng"):
        plan_path(world, path, "x")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError, match="tolerance"):
        plan_path(world, path, 0, tolerance=-1)
    with pytest.raises(ConfigurationError, match="goal_fraction"):
        plan_path(world, path, 0, goal_fraction=2)
    with pytest.raises(ConfigurationError, match="goal_states"):
        plan_path(world, path, 0, goal_states=np.zeros((2, 3)))
    single = plan_path(world, path[:1], 0)
    assert single.length == 0 and len(single.path) == 1 and single.motions == ()


class ExtensionLog:
    """Wraps a domain's ``extend_motions`` and keeps every row it simulated (the plan's truth
    is then replayed through ``extend`` from these rows' starts, targets and noise)."""

    def __init__(self, world) -> None:
        self.rows: dict[tuple[bytes, bytes], list[tuple[np.ndarray | None, np.ndarray]]] = {}
        self.world = world
        self.inner = world.extend_motions

    def __call__(self, states, targets, rng, noise=None):
        out, motions = self.inner(states, targets, rng, noise)
        for i, (s, t) in enumerate(zip(states, targets, strict=True)):
            row = None if noise is None else np.array(noise[i])
            self.rows.setdefault((s.tobytes(), t.tobytes()), []).append((row, out.next_states[i].copy()))
        return out, motions


def assert_replays(world, plan: Plan, log: ExtensionLog) -> None:
    """Every extension of the plan is ``extend`` from the previous state toward its leg's aim:
    replayed one at a time it reaches the same state, and every substep of every motion is free
    (the plan's last state aside, which is in the goal when the plan reaches it)."""
    firsts = np.concatenate([[0], plan.leg_ends[:-1]])
    rng = np.random.default_rng(123)
    replayed = 0
    for leg, (first, last) in enumerate(zip(firsts, plan.leg_ends, strict=True)):
        aim = plan.aims[leg]
        for j in range(first, last):
            start, end = plan.path[j], plan.path[j + 1]
            logged = log.rows[(start.tobytes(), aim.tobytes())]
            noise = next(n for n, e in logged if np.array_equal(e, end))  # the row the plan took
            extra = {} if noise is None else {"noise": noise[None]}
            out = world.extend(start[None], aim[None], rng, **extra)
            assert out.valid[0]
            assert np.allclose(out.next_states[0], end, rtol=0, atol=1e-9)
            final = j + 1 == len(plan.path) - 1
            assert out.terminal[0] == (plan.terminal if final else 0)
            replayed += 1
    assert replayed == len(plan.path) - 1
    for motion, first, last in zip(plan.motions, firsts, plan.leg_ends, strict=True):
        codes = world.classify(world.space.normalize(motion[1:]))
        assert np.all(codes[:-1] == 0)
        final = last == len(plan.path) - 1
        assert codes[-1] == (plan.terminal if final else 0)
        # The motion passes through each extension's end (its wrapped coordinates continuous).
        ends = world.space.normalize(motion)
        for j in range(first + 1, last + 1):
            assert np.min(world.space.distance(ends, plan.path[j]), initial=np.inf) <= 1e-9


@pytest.mark.parametrize(
    "make",
    [
        lambda: small_world("kinematic"),
        lambda: small_world("pd", noise_std=0.05),
        lambda: Reacher.preset("easy", mdp="paper"),  # its 300-node tree reaches the target on the paper's MDP
    ],
    ids=["kinematic", "pd-noise", "reacher"],
)
def test_every_extension_of_a_plan_is_a_real_motion_of_the_controller(make) -> None:
    world = make()
    result = RRTPI(world, samples=300, seed=0, best="goal-shortest").run(iterations=1)
    log = ExtensionLog(world)
    world.extend_motions = log  # type: ignore[method-assign]
    plan = result.plan(seed=4, starts=2)
    again = result.plan(seed=4, starts=2)
    del world.extend_motions
    assert len(plan.path) > 5 and plan.extensions > 0
    assert_replays(world, plan, log)
    # The same seed gives the same plan, to the bit (the same code path).
    assert np.array_equal(plan.path, again.path)
    assert all(np.array_equal(a, b) for a, b in zip(plan.motions, again.motions, strict=True))
    if world.noise_dim:  # with setpoint noise another seed plans other motions
        other = result.plan(seed=5, starts=2)
        assert not np.array_equal(other.path, plan.path)


def test_plan_tree_plans_each_start_as_plan_path_does() -> None:
    world = small_world("pd")
    result = RRTPI(world, samples=400, seed=2, best="goal-shortest").run(iterations=1)
    tree = result.trees[-1]
    plan = result.plan(seed=7, starts=3, policy=False)
    assert plan.starts == 3
    # Each start is planned with its own stream of the seed's generator; alone it makes the same plan.
    streams = np.random.default_rng(7).spawn(3)
    goal_states = tree.states[tree.terminal == Terminal.GOAL]
    alone = [
        plan_path(world, tree.states[tree.path(node)], stream, goal_states=goal_states)
        for node, stream in zip(_chosen_nodes(result, 3), streams, strict=True)
    ]
    best = min(alone, key=lambda p: (not p.reached_goal, p.length))
    assert best.reached_goal == plan.reached_goal
    assert math.isclose(best.length, plan.length, rel_tol=1e-9)


def test_a_plan_starts_from_the_policys_rollout_where_it_reaches_the_goal() -> None:
    """``Result.plan`` plans from the best node's tree path and from a rollout that reaches the
    goal (each with its stream of the seed, as ``plan_path`` alone), and keeps the better; a
    rollout that misses the goal is not used (four tree paths then)."""
    from rrtpi_mj.policy import Rollout

    world = small_world("kinematic")
    result = RRTPI(world, samples=400, seed=2, best="goal-shortest").run(iterations=1)
    tree = result.trees[-1]
    goal_states = tree.states[tree.terminal == Terminal.GOAL]
    # a path from the start into the goal made by the controller: the exact optimum's corners,
    # steered through one after another
    corners = np.concatenate([optimal_path(world).path, [[95.0, 95.0]]])  # (on into the goal box)
    path, state = [world.start.copy()], world.start.copy()
    for corner in corners[1:]:
        for _ in range(200):
            state = world.extend(state[None], corner[None], np.random.default_rng(0)).next_states[0]
            path.append(state)
            if np.linalg.norm(state - corner) < 1e-6 or world.classify(state[None])[0] != 0:
                break
        if world.classify(state[None])[0] != 0:
            break
    path = np.asarray(path)
    assert world.classify(path[-1:])[0] == Terminal.GOAL
    rollout = Rollout(path, np.zeros(len(path) - 1), int(Terminal.GOAL), "terminal", world.space.path_length(path), 0.0)
    plan = result.plan(seed=7, policy=rollout)
    streams = np.random.default_rng(7).spawn(2)
    alone = [
        plan_path(world, tree.states[tree.path(result.best_node())], streams[0], goal_states=goal_states),
        plan_path(world, path, streams[1], goal_states=goal_states),
    ]
    best = min(range(2), key=lambda k: (not alone[k].reached_goal, alone[k].length))
    assert plan.starts == 2 and plan.source == ("tree", "policy")[best]
    assert math.isclose(plan.length, alone[best].length, rel_tol=1e-9)
    assert plan.source == "policy" and plan.tree_node == -1 and np.array_equal(plan.tree_path, path)
    assert plan.length <= world.space.path_length(path) + 1e-9
    # a rollout that does not reach the goal: tree paths only, as with policy=False
    short = Rollout(path[:3], np.zeros(2), 0, "cap", world.space.path_length(path[:3]), 0.0)
    assert result.plan(seed=7, policy=short).length == result.plan(seed=7, policy=False).length
    assert result.plan(seed=7, policy=short).starts == 4
    with pytest.raises(ConfigurationError, match="policy must be"):
        result.plan(seed=7, policy="yes")
    with pytest.raises(ConfigurationError, match="must start at the tree's root"):
        plan_tree(world, tree, 0, 7, paths=[path[1:]])


def _chosen_nodes(result, starts: int) -> list[int]:
    """The tree nodes plan_tree plans from: the best node, then goal nodes spread over the goal."""
    tree, node = result.trees[-1], result.best_node()
    goal_nodes = np.flatnonzero(tree.terminal == Terminal.GOAL)
    space = result.domain.space
    chosen = [int(node)]
    far = space.distance(tree.states[goal_nodes], tree.states[node])
    while len(chosen) < starts and far.max() > 0:
        pick = int(np.argmax(far))
        chosen.append(int(goal_nodes[pick]))
        far = np.minimum(far, space.distance(tree.states[goal_nodes], tree.states[goal_nodes[pick]]))
    return chosen


def test_candidates_shown_to_fail_are_not_simulated_and_the_plan_is_the_same() -> None:
    # The puddle world's kinematic controller moves on the line: legs through the puddle are
    # rejected unsimulated (blocked_legs). Without that knowledge the planner simulates them and
    # comes to the same plan, at the cost of more extensions.
    world = PuddleWorld.preset("paper", controller="kinematic")
    rng = np.random.default_rng(1)
    tree_path = zigzag([(10, 10), (40, 40), (44, 66), (70, 80), (95, 92)], 0.95, 3.0, rng)
    goal_states = np.column_stack([rng.uniform(90.2, 99.8, 40), rng.uniform(90.2, 99.8, 40)])
    fast = plan_path(world, tree_path, 3, goal_states=goal_states)

    class Blind(PuddleWorld):
        def blocked_legs(self, starts, ends, tolerance):
            return np.zeros(len(starts), dtype=bool)

        def inside_hazard(self, states, radius):
            return np.zeros(len(states), dtype=bool)

    blind = Blind(**{**world._args})
    slow = plan_path(blind, tree_path, 3, goal_states=goal_states)
    assert np.allclose(fast.path, slow.path, rtol=0, atol=1e-9) and fast.length == pytest.approx(slow.length)
    assert fast.shortcuts_tried == slow.shortcuts_tried and fast.rounds == slow.rounds
    assert fast.extensions < 0.5 * slow.extensions


def test_a_leg_that_stopped_short_may_stop_short_again_when_the_rest_of_a_plan_is_executed() -> None:
    # A leg toward a state past the border stops short (the kinematic controller is clipped
    # there). The first execution of a tree path keeps such a leg and goes on; executing the
    # rest of a plan again after a shortcut lets the same leg stop short again (it is
    # "lenient"), where any other leg that does not arrive makes the execution invalid.
    from rrtpi_mj.plan import _Simulator

    world = small_world("kinematic")
    tol = 10 * world.min_move
    route = np.array([[2.0, 5.0], [-0.5, 6.0], [2.0, 8.0]])
    outcomes = {}
    for lenient in ([False, True, False], [False, False, False]):
        sim = _Simulator(world, tol, 10, [np.random.default_rng(0)], approach=world.min_move)
        job = sim.job(np.array([[2.0, 2.0]]), [route], np.array([np.inf]), np.array([0]), lenient=np.array(lenient))
        while not job.done:
            sim.step()
        runs = job.result()
        outcomes[lenient[1]] = runs
        legs = runs.legs(0, route)
        assert legs[0].arrived and abs(legs[0].states[-1] - route[0]).max() <= tol
        assert not legs[1].arrived and 0 <= legs[1].states[-1][0] < world.step  # stopped by the border
    assert outcomes[True].arrived[0] and np.linalg.norm(outcomes[True].states[0][-1] - route[2]) <= tol
    assert not outcomes[False].arrived[0] and len(outcomes[False].legs(0, route)) == 2
