"""Whether arrays form a sample tree: their shapes and dtypes, and the parent links between them.

One check for everything that takes a tree's arrays from outside the planner: the run
directory's and the checkpoint's readers (which refuse a corrupt file) and
``rrtpi_mj.invariants`` (which reports every broken promise).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

__all__ = ["TreeArrayProblems", "describe_ids", "not_reaching_root", "tree_array_problems"]

#: how many node ids a message shows
_SHOW = 5


def describe_ids(mask_or_ids: np.ndarray) -> str:
    """The first few ids of a boolean mask or an id array, as text."""
    arr = np.asarray(mask_or_ids)
    ids = np.flatnonzero(arr) if arr.dtype == bool else arr.reshape(-1)
    head = ", ".join(str(int(i)) for i in ids[:_SHOW])
    return f"{len(ids)} node(s) ({head}{', ...' if len(ids) > _SHOW else ''})"


def not_reaching_root(parents: np.ndarray) -> np.ndarray:
    """Ids of the nodes whose parent links never reach the root (valid indices assumed)."""
    n = len(parents)
    status = np.zeros(n, dtype=np.int8)  # 0 unknown, 1 reaches the root, 2 does not
    status[0] = 1
    for start in range(n):
        if status[start]:
            continue
        chain = []
        node = start
        on_chain: set[int] = set()
        while status[node] == 0 and node not in on_chain:
            chain.append(node)
            on_chain.add(node)
            node = int(parents[node])
        verdict = status[node] if status[node] else 2  # a node met twice: a cycle
        status[chain] = verdict
    return np.flatnonzero(status == 2)


class TreeArrayProblems(NamedTuple):
    """What is wrong with a tree's arrays, one line per problem, by kind.

    Attributes:
        shapes: the arrays' shapes and the parents' dtype; when any, nothing else was checked.
        arrivals: the arrivals' shape (they must have the states').
        links: the parent links: the root's parent -1, valid node ids, no self-loops, no cycles.
            When any, the links cannot be walked.
        order: parents that do not precede their children (``parents[i] < i``), when asked for.
    """

    shapes: list[str]
    arrivals: list[str]
    links: list[str]
    order: list[str]

    @property
    def ok(self) -> bool:
        """Whether there is no problem of any kind."""
        return not (self.shapes or self.arrivals or self.links or self.order)

    def all(self) -> list[str]:
        """Every problem, in the order above."""
        return [*self.shapes, *self.arrivals, *self.links, *self.order]


def tree_array_problems(
    states: np.ndarray,
    parents: np.ndarray,
    rewards: np.ndarray,
    terminal: np.ndarray,
    *,
    arrivals: np.ndarray | None = None,
    dim: int | None = None,
    extra: Mapping[str, np.ndarray] | None = None,
    ordered: bool = True,
) -> TreeArrayProblems:
    """Check that arrays are a tree's (``rrtpi_mj.rrst.Tree``): shapes, dtype and parent links.

    Args:
        states: (N, d) node states, N >= 1 (d = ``dim`` when given).
        parents: (N,) integer parent of each node; -1 for the root (node 0) alone.
        rewards: (N,) and terminal: (N,) per node.
        arrivals: (N, d) or None.
        dim: the state dimension the states must have; None: any.
        extra: further per-node arrays by name (e.g. ``values``), each of shape (N,).
        ordered: also require every parent to precede its child (``parents[i] < i``), which
            ConstructRRST's trees promise.

    Returns:
        The problems, by kind (``TreeArrayProblems.ok`` when there are none). This never raises
        on malformed arrays: callers decide what a problem means (a corrupt file, a broken
        invariant).
    """
    states, parents = np.asarray(states), np.asarray(parents)
    n = len(states) if states.ndim else 0
    if states.ndim != 2 or (dim is not None and states.shape[1] != dim) or n == 0:
        wanted = "d" if dim is None else dim
        return TreeArrayProblems([f"states must have shape (N >= 1, {wanted}), got {states.shape}"], [], [], [])
    shapes = [
        f"{name} must have shape ({n},), got {np.shape(arr)}"
        for name, arr in (("parents", parents), ("rewards", rewards), ("terminal", terminal), *(extra or {}).items())
        if np.shape(arr) != (n,)
    ]
    if shapes:
        return TreeArrayProblems(shapes, [], [], [])
    if not np.issubdtype(parents.dtype, np.integer):
        return TreeArrayProblems([f"parents must be integers, got dtype {parents.dtype}"], [], [], [])
    arrival_problems = []
    if arrivals is not None and np.shape(arrivals) != states.shape:
        arrival_problems.append(f"arrivals must have the states' shape {states.shape}, got {np.shape(arrivals)}")
    parents = parents.astype(np.int64)
    links, order = [], []
    walkable = True
    if parents[0] != -1:
        links.append(f"the root (node 0) must have parent -1, got {parents[0]}")
        walkable = False
    child = np.arange(1, n)
    bad_index = (parents[1:] < 0) | (parents[1:] >= n)
    if bad_index.any():
        links.append(f"parents must be node ids in [0, {n}) (only the root has -1): {describe_ids(child[bad_index])}")
        walkable = False
    if walkable:
        late = parents[1:] >= child
        self_loop = parents[1:] == child
        if self_loop.any():
            links.append(f"nodes are their own parent: {describe_ids(child[self_loop])}")
            walkable = False
        # parents that all precede their children cannot form a cycle: the walk is skipped then
        unreachable = not_reaching_root(parents) if walkable and late.any() else np.zeros(0, dtype=np.int64)
        if len(unreachable):
            links.append(f"parent links form a cycle (never reach the root): {describe_ids(unreachable)}")
            walkable = False
        if walkable and ordered and late.any():
            order.append(f"parents must precede their children (parents[i] < i): {describe_ids(child[late])}")
    return TreeArrayProblems([], arrival_problems, links, order)
