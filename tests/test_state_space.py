"""Tests of StateSpace (wrap-around metric, normalisation, bounds) and first_region_entry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rrtpi_mj.domains.base import StateSpace, Terminal, first_region_entry
from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.regions import Box, Capsule, Disc

# difference() computes inf * 0 on the unwrapped axes before discarding it, which warns; that
# is pinned down in test_difference_raises_no_floating_point_error, and silenced elsewhere.

TWO_PI = 2 * math.pi
# (x, y) plain, theta wrapped on [-pi, pi), phi wrapped on [0, 1).
SPACE = StateSpace((0.0, -5.0, -math.pi, 0.0), (10.0, 5.0, math.pi, 1.0), (False, False, True, True))
PERIODS = np.array([np.inf, np.inf, TWO_PI, 1.0])


def brute_axis_distance(x: np.ndarray, y: np.ndarray, period: float) -> np.ndarray:
    """min over k of |x - y + k period| (|k| up to the turns apart + 1), or |x - y| if unwrapped."""
    if not np.isfinite(period):
        return np.abs(x - y)
    k_max = int(np.max(np.abs(x - y)) // period) + 1
    return np.min([np.abs(x - y + k * period) for k in range(-k_max, k_max + 1)], axis=0)


def brute_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    per_axis = [brute_axis_distance(a[..., j], b[..., j], PERIODS[j]) for j in range(4)]
    return np.sqrt(np.sum(np.square(per_axis), axis=0))


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    return SPACE.sample_uniform(n, rng)


class TestSpaceBasics:
    def test_attributes(self):
        assert SPACE.dim == 4
        np.testing.assert_array_equal(SPACE.period, PERIODS)
        assert SPACE.volume == pytest.approx(10 * 10 * TWO_PI * 1.0)
        assert SPACE.low == (0.0, -5.0, -math.pi, 0.0)
        assert SPACE.wrap == (False, False, True, True)

    def test_period_is_a_copy(self):
        """The space is frozen: changing the array it hands out changes nothing it computes."""
        space = StateSpace((0.0, -math.pi), (1.0, math.pi), (False, True))
        before = space.difference(np.array([0.0, 3.0]), np.array([0.5, -3.0]))
        space.period[:] = 1.0
        np.testing.assert_array_equal(space.period, [np.inf, TWO_PI])
        np.testing.assert_array_equal(space.difference(np.array([0.0, 3.0]), np.array([0.5, -3.0])), before)
        np.testing.assert_allclose(before, [0.5, TWO_PI - 6.0])

    def test_default_wrap_is_none(self):
        space = StateSpace((0, 0), (1, 2))
        assert space.wrap == (False, False)
        assert np.all(np.isinf(space.period))
        a, b = np.array([0.1, 0.1]), np.array([0.9, 1.9])
        np.testing.assert_allclose(space.difference(a, b), [0.8, 1.8])
        np.testing.assert_array_equal(space.normalize(np.array([5.0, -3.0])), [5.0, -3.0])

    def test_sample_uniform(self):
        rng = np.random.default_rng(0)
        s = SPACE.sample_uniform(20000, rng)
        assert s.shape == (20000, 4)
        assert np.all(s >= SPACE.low) and np.all(s < SPACE.high)
        centre = (np.array(SPACE.high) + np.array(SPACE.low)) / 2
        span = np.array(SPACE.high) - np.array(SPACE.low)
        assert np.all(np.abs(s.mean(axis=0) - centre) < 4 * span / np.sqrt(12 * 20000))


class TestDifferenceDistance:
    def test_hand_values(self):
        space = StateSpace((-math.pi,), (math.pi,), (True,))
        # From 3 to -3 the short way is forward across the seam: 2 pi - 6.
        assert space.difference(np.array([3.0]), np.array([-3.0]))[0] == pytest.approx(TWO_PI - 6)
        assert space.difference(np.array([-3.0]), np.array([3.0]))[0] == pytest.approx(6 - TWO_PI)
        assert space.distance(np.array([3.0]), np.array([-3.0])) == pytest.approx(TWO_PI - 6)
        assert space.difference(np.array([0.0]), np.array([1.0]))[0] == pytest.approx(1.0)
        # Exactly half a turn: the difference is -pi (the interval is [-pi, pi)).
        assert space.difference(np.array([0.0]), np.array([math.pi]))[0] == pytest.approx(-math.pi)

    def test_against_brute_force(self):
        rng = np.random.default_rng(1)
        a = random_states(rng, 5000)
        b = random_states(rng, 5000)
        diff = SPACE.difference(a, b)
        assert diff.shape == (5000, 4)
        for j in range(4):
            np.testing.assert_allclose(
                np.abs(diff[:, j]), brute_axis_distance(a[:, j], b[:, j], PERIODS[j]), atol=1e-12
            )
        # Plain axes: exactly b - a; wrapped axes: b - a up to whole periods.
        np.testing.assert_array_equal(diff[:, :2], b[:, :2] - a[:, :2])
        turns = (b[:, 2:] - a[:, 2:] - diff[:, 2:]) / PERIODS[2:]
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        # Within half a period on wrapped axes.
        assert np.all(np.abs(diff[:, 2:]) <= PERIODS[2:] / 2 + 1e-12)
        np.testing.assert_allclose(SPACE.distance(a, b), brute_distance(a, b), atol=1e-12)

    def test_unnormalised_inputs(self):
        # Angles many turns away from [low, high) still give the short way round.
        rng = np.random.default_rng(2)
        a = random_states(rng, 2000)
        b = random_states(rng, 2000)
        b_far = b.copy()
        b_far[:, 2] += TWO_PI * rng.integers(-5, 6, size=2000)
        b_far[:, 3] += rng.integers(-5, 6, size=2000)
        np.testing.assert_allclose(SPACE.distance(a, b_far), brute_distance(a, b), atol=1e-9)

    def test_symmetric_and_broadcasting(self):
        rng = np.random.default_rng(3)
        a = random_states(rng, 300)
        b = random_states(rng, 300)
        np.testing.assert_allclose(SPACE.distance(a, b), SPACE.distance(b, a), atol=1e-12)
        one = SPACE.distance(a[0], b)
        assert one.shape == (300,)
        np.testing.assert_allclose(one, brute_distance(np.broadcast_to(a[0], b.shape), b), atol=1e-12)
        assert np.ndim(SPACE.distance(a[0], b[0])) == 0

    def test_difference_raises_no_floating_point_error(self):
        space = StateSpace((0.0, -math.pi), (1.0, math.pi), (False, True))
        with np.errstate(all="raise"):
            diff = space.difference(np.array([0.2, 3.0]), np.array([0.7, -3.0]))
        np.testing.assert_allclose(diff, [0.5, TWO_PI - 6])

    @settings(max_examples=150, deadline=None)
    @given(
        x=st.floats(-50, 50, allow_nan=False),
        y=st.floats(-50, 50, allow_nan=False),
    )
    def test_wrapped_difference_hypothesis(self, x, y):
        space = StateSpace((-math.pi,), (math.pi,), (True,))
        d = space.difference(np.array([x]), np.array([y]))[0]
        assert abs(d) == pytest.approx(brute_axis_distance(np.array(x), np.array(y), TWO_PI), abs=1e-9)
        assert -math.pi - 1e-9 <= d <= math.pi + 1e-9


class TestNormalize:
    def test_hand_values(self):
        space = StateSpace((0.0, -math.pi), (1.0, math.pi), (False, True))
        out = space.normalize(np.array([[5.0, 3 * math.pi / 2], [-2.0, -math.pi], [0.5, math.pi]]))
        np.testing.assert_allclose(out, [[5.0, -math.pi / 2], [-2.0, -math.pi], [0.5, -math.pi]])

    def test_random_values(self):
        rng = np.random.default_rng(4)
        states = rng.uniform(-100, 100, size=(5000, 4))
        out = SPACE.normalize(states)
        # Plain axes untouched.
        np.testing.assert_array_equal(out[:, :2], states[:, :2])
        low, high = np.array(SPACE.low[2:]), np.array(SPACE.high[2:])
        assert np.all(out[:, 2:] >= low) and np.all(out[:, 2:] < high)
        turns = (states[:, 2:] - out[:, 2:]) / PERIODS[2:]
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)
        # Idempotent, and distances are unchanged.
        np.testing.assert_allclose(SPACE.normalize(out), out, atol=1e-12)
        np.testing.assert_allclose(SPACE.distance(states, out), 0.0, atol=1e-9)

    @settings(max_examples=150, deadline=None)
    @given(x=st.floats(-1e3, 1e3, allow_nan=False))
    def test_normalize_hypothesis(self, x):
        space = StateSpace((-math.pi,), (math.pi,), (True,))
        y = space.normalize(np.array([x]))[0]
        assert -math.pi <= y < math.pi
        assert brute_axis_distance(np.array(x), np.array(y), TWO_PI) == pytest.approx(0.0, abs=1e-9)

    @pytest.mark.parametrize(
        "low, high, x",
        [(0.0, 1.0, -1e-17), (-math.pi, math.pi, np.nextafter(-math.pi, -np.inf))],
    )
    def test_normalize_just_below_low_stays_below_high(self, low, high, x):
        space = StateSpace((low,), (high,), (True,))
        y = space.normalize(np.array([x]))[0]
        assert low <= y < high, y


class TestContainsAndPathLength:
    def test_contains_closed_box(self):
        space = StateSpace((0.0, 0.0), (2.0, 1.0))
        pts = np.array([[0.0, 0.0], [2.0, 1.0], [1.0, 0.5], [2.0 + 1e-12, 0.5], [1.0, -1e-12], [-5, -5]])
        assert space.contains(pts).tolist() == [True, True, True, False, False, False]
        assert space.contains(np.array([1.0, 0.5])).tolist() == [True]

    def test_contains_ignores_wrapped_axes(self):
        space = StateSpace((0.0, -math.pi), (1.0, math.pi), (False, True))
        pts = np.array([[0.5, 100.0], [0.5, -100.0], [1.5, 0.0]])
        assert space.contains(pts).tolist() == [True, True, False]

    def test_path_length_plain(self):
        space = StateSpace((-10.0, -10.0), (10.0, 10.0))
        square = np.array([[0, 0], [3, 0], [3, 4], [0, 4], [0, 0]], dtype=float)
        assert space.path_length(square) == pytest.approx(14.0)
        assert space.path_length(np.array([[0.0, 0.0], [3.0, 4.0]])) == pytest.approx(5.0)
        assert space.path_length(square[:1]) == 0.0
        assert space.path_length(np.empty((0, 2))) == 0.0

    def test_path_length_wraps(self):
        space = StateSpace((0.0, -math.pi), (10.0, math.pi), (False, True))
        # Across the seam: 3.0 -> -3.0 is 2 pi - 6 the short way.
        path = np.array([[0.0, 3.0], [0.0, -3.0], [0.0, -2.0]])
        assert space.path_length(path) == pytest.approx((TWO_PI - 6) + 1.0)

    def test_path_length_against_brute_force(self):
        rng = np.random.default_rng(5)
        path = random_states(rng, 50)
        expected = brute_distance(path[:-1], path[1:]).sum()
        assert SPACE.path_length(path) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "low, high, wrap, match",
    [
        ((0.0, 1.0), (1.0, 1.0), (), "low < high"),
        ((0.0,), (-1.0,), (), "low < high"),
        ((0.0, math.nan), (1.0, 1.0), (), "finite"),
        ((0.0, 0.0), (math.inf, 1.0), (), "finite"),
        ((-math.inf,), (1.0,), (), "finite"),
        ((0.0, 0.0), (1.0,), (), "same length"),
        ((0.0, 0.0), (1.0, 1.0), (True,), "same length"),
        ((), (), (), "same length"),
    ],
)
def test_invalid_bounds(low, high, wrap, match):
    with pytest.raises(ConfigurationError, match=match):
        StateSpace(low, high, wrap)


# --------------------------------------------------------------------------------------------
# first_region_entry

BOX = Box((0.0, 0.0), (1.0, 1.0))


def test_corner_clip_between_samples_is_detected():
    # Segment 1 runs from (-0.2, 0.5) to (0.5, 1.2): x > 0 for t > 2/7, y < 1 for t < 5/7,
    # so it cuts the corner near (0, 1) with both ends (and every path sample) outside.
    path = np.array([[[-0.5, 0.2], [-0.2, 0.5], [0.5, 1.2], [2.0, 2.0]]])
    assert not BOX.contains(path[0]).any()
    entry = first_region_entry(path, [BOX], [int(Terminal.HAZARD)])
    assert entry.segment.tolist() == [1]
    assert entry.code.tolist() == [Terminal.HAZARD]
    assert entry.t[0] == pytest.approx(0.5)  # the middle of the chord (2/7, 5/7)
    p0, p1 = path[0, 1], path[0, 2]
    stop = p0 + entry.t[0] * (p1 - p0)
    np.testing.assert_allclose(stop, [0.15, 0.85])
    assert BOX.contains(stop)[0]


def test_end_inside_stops_at_the_end():
    path = np.array([[[-1.0, 0.5], [-0.5, 0.5], [0.5, 0.5], [2.0, 0.5]]])
    entry = first_region_entry(path, [BOX], [1])
    assert entry.segment.tolist() == [1]
    assert entry.t.tolist() == [1.0]
    assert entry.code.tolist() == [1]


def test_no_hit():
    path = np.array([[[-1.0, -1.0], [-0.5, 2.0], [3.0, 3.0]], [[2.0, 0.0], [2.0, 1.0], [1.0, 1.0]]])
    entry = first_region_entry(path, [BOX, Disc((5.0, 5.0), 1.0)], [1, 2])
    assert entry.segment.tolist() == [-1, -1]
    assert entry.code.tolist() == [0, 0]
    assert entry.code.dtype == np.int8


def test_earliest_region_wins_across_segments():
    goal = Disc((5.0, 0.0), 1.0)
    hazard = Box((1.0, -1.0), (2.0, 1.0))
    # Enters the hazard on segment 0 and would reach the goal on segment 2.
    path = np.array([[[0.0, 0.0], [1.5, 0.0], [3.0, 0.0], [5.0, 0.0]]])
    entry = first_region_entry(path, [goal, hazard], [Terminal.GOAL, Terminal.HAZARD])
    assert entry.segment.tolist() == [0]
    assert entry.code.tolist() == [Terminal.HAZARD]
    assert entry.t.tolist() == [1.0]


def test_earliest_region_wins_within_a_segment():
    first = Disc((2.0, 0.0), 0.5)  # entered at x = 1.5
    second = Box((3.0, -1.0), (4.0, 1.0))  # entered at x = 3
    path = np.array([[[0.0, 0.0], [5.0, 0.0]]])
    for regions, codes in (([first, second], [3, 4]), ([second, first], [4, 3])):
        entry = first_region_entry(path, regions, codes)
        assert entry.segment.tolist() == [0]
        assert entry.code.tolist() == [3]
        # The stop is the middle of the disc's chord (1.5, 2.5): x = 2, t = 0.4.
        assert entry.t[0] == pytest.approx(0.4)


def test_batch_of_motions():
    cap = Capsule((0.0, 3.0), (4.0, 3.0), 0.5)
    path = np.array(
        [
            [[-1.0, 0.5], [0.5, 0.5], [0.5, 0.6]],  # box on segment 0, end inside
            [[2.0, 2.0], [2.0, 2.4], [2.0, 5.0]],  # capsule on segment 1, crossing
            [[5.0, 5.0], [6.0, 6.0], [7.0, 7.0]],  # nothing
            [[0.5, -1.0], [0.5, -0.5], [0.5, 5.0]],  # box first (y in (0, 1)), then capsule
        ]
    )
    entry = first_region_entry(path, [cap, BOX], [2, 1])
    assert entry.segment.tolist() == [0, 1, -1, 1]
    assert entry.code.tolist() == [1, 2, 0, 1]
    assert entry.t[0] == 1.0
    # Segment (2, 2.4) -> (2, 5) is inside for 2.5 < y < 3.5: t in (0.1/2.6, 1.1/2.6).
    assert entry.t[1] == pytest.approx(0.6 / 2.6)
    # Segment (0.5, -0.5) -> (0.5, 5) is in the box for 0 < y < 1: chord middle y = 0.5.
    assert entry.t[3] == pytest.approx(1.0 / 5.5)


def test_two_samples_only():
    entry = first_region_entry(np.array([[[-1.0, 0.5], [2.0, 0.5]]]), [BOX], [1])
    assert entry.segment.tolist() == [0]
    assert entry.t[0] == pytest.approx(0.5)


def test_entry_on_the_computed_box_edge_is_not_missed():
    """Review find: contains() can accept a point that lies exactly on the computed bounding
    box's edge; the prefilter of first_region_entry must not skip it."""
    from rrtpi_mj.domains.base import first_region_entry
    from rrtpi_mj.regions import Capsule, Disc

    disc = Disc((-0.15, 0.10), 0.015)
    assert disc.contains(np.array([[-0.135, 0.1]]))[0]
    entry = first_region_entry(np.array([[[-0.13, 0.1], [-0.135, 0.1]]]), [disc], [1])
    assert entry.segment[0] == 0 and entry.code[0] == 1
    cap = Capsule((1, 7), (3, 9), 0.7)
    path = np.array([[[3.0, 9.8], [3.0, 9.7]]])
    if cap.contains(path[0, 1:])[0]:
        assert first_region_entry(path, [cap], [2]).code[0] == 2


def test_finite_segments_before_a_nan_are_still_tested():
    from rrtpi_mj.domains.base import first_region_entry
    from rrtpi_mj.regions import Box

    path = np.array([[[0.0, 0.5], [2.0, 0.5], [np.nan, np.nan]]])
    entry = first_region_entry(path, [Box((1, 0), (3, 1))], [1])
    assert entry.segment[0] == 0 and entry.code[0] == 1


def test_clip_bounds_are_the_box_widened_with_wrapped_axes_open():
    space = StateSpace((0.0, -math.pi, 2.0), (10.0, math.pi, 3.0), (False, True, False))
    low, high = space.clip_bounds()
    assert low.tolist() == [0.0, -math.inf, 2.0] and high.tolist() == [10.0, math.inf, 3.0]
    low, high = space.clip_bounds(0.25)
    assert low.tolist() == [-0.25, -math.inf, 1.75] and high.tolist() == [10.25, math.inf, 3.25]
    # clipping keeps a wrapped coordinate as it is and pulls the others back onto the box
    states = np.array([[-1.0, 7.0, 2.5], [11.0, -7.0, 3.5]])
    assert np.clip(states, *space.clip_bounds()).tolist() == [[0.0, 7.0, 2.5], [10.0, -7.0, 3.0]]


def test_state_space_has_its_own_module_and_the_old_paths_still_work():
    import rrtpi_mj.domains
    import rrtpi_mj.domains.base
    import rrtpi_mj.state_space

    assert rrtpi_mj.domains.StateSpace is rrtpi_mj.state_space.StateSpace
    assert rrtpi_mj.domains.base.StateSpace is rrtpi_mj.state_space.StateSpace
    assert StateSpace.__module__ == "rrtpi_mj.state_space"
