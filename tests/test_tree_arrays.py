"""The shared check of a tree's arrays (rrtpi_mj.tree_arrays), on hand-made trees."""

from __future__ import annotations

import re

import numpy as np
import pytest

from rrtpi_mj.tree_arrays import not_reaching_root, tree_array_problems

STATES = np.zeros((4, 2))
ZEROS = np.zeros(4)


def _check(parents, **kwargs):
    return tree_array_problems(STATES, np.asarray(parents), ZEROS, ZEROS.astype(np.int8), **kwargs)


def test_a_well_formed_tree_has_no_problem():
    found = _check([-1, 0, 0, 1], dim=2, arrivals=STATES, extra={"values": ZEROS})
    assert found.ok and found.all() == []


@pytest.mark.parametrize(
    "states, dim, match",
    [
        (np.zeros(4), None, r"\(N >= 1, d\), got \(4,\)"),
        (np.zeros((4, 3)), 2, r"\(N >= 1, 2\), got \(4, 3\)"),
        (np.zeros((0, 2)), 2, r"\(N >= 1, 2\), got \(0, 2\)"),
    ],
)
def test_wrong_states_stop_the_check(states, dim, match):
    per_node = np.zeros(len(states))
    found = tree_array_problems(states, per_node.astype(int), per_node, per_node, dim=dim)
    assert len(found.shapes) == 1 and found.all() == found.shapes and not found.ok
    assert re.search("^states must have shape " + match, found.shapes[0])


def test_each_per_node_array_is_named():
    found = tree_array_problems(STATES, np.array([-1, 0, 0]), ZEROS, ZEROS, extra={"values": np.zeros((4, 1))})
    assert found.shapes == ["parents must have shape (4,), got (3,)", "values must have shape (4,), got (4, 1)"]
    assert _check([-1.0, 0, 0, 1]).shapes == ["parents must be integers, got dtype float64"]


def test_arrivals_of_another_shape():
    assert _check([-1, 0, 0, 1], arrivals=np.zeros((3, 2))).arrivals == [
        "arrivals must have the states' shape (4, 2), got (3, 2)"
    ]


def test_parent_links():
    assert _check([0, 0, 0, 1]).links[0] == "the root (node 0) must have parent -1, got 0"
    assert "node ids in [0, 4)" in _check([-1, 0, 7, -1]).links[0]
    assert _check([-1, 0, 2, 1]).links == ["nodes are their own parent: 1 node(s) (2)"]
    # 2 -> 3 -> 2 never reaches the root; 1 does
    assert _check([-1, 0, 3, 2]).links == ["parent links form a cycle (never reach the root): 2 node(s) (2, 3)"]
    np.testing.assert_array_equal(not_reaching_root(np.array([-1, 0, 3, 2])), [2, 3])


def test_order_is_asked_for_separately():
    # acyclic, but node 1 hangs below node 3
    found = _check([-1, 3, 0, 2])
    assert found.links == []
    assert found.order == ["parents must precede their children (parents[i] < i): 1 node(s) (1)"]
    assert _check([-1, 3, 0, 2], ordered=False).ok
