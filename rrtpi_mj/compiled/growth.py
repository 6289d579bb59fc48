"""ConstructRRST's inner loops, compiled: the one-sample-at-a-time loop of a straight-line model, and
the settle of a speculative round.

Both make every decision of Algorithm 2 the way the one-sample-at-a-time loop makes it
through the index (``rrtpi_mj.compiled.kdtree``): squared distances from ``dist2``, the nearest
node the smallest (squared distance, id), a sample reached and an end a duplicate when the
square root of that distance is below ``min_move``. A round's own nodes are compared by brute
force with the same ``dist2``, and their ids follow the tree's, so a round settles each sample
exactly as the loop would, in any batch, on any CPU.
"""

from __future__ import annotations

import math

import numpy as np

from rrtpi_mj.compiled import jit, kdtree, planar

__all__ = ["REACHED", "SKIPPED", "EXTENDED", "grow_straight", "settle_pass"]

REACHED, SKIPPED, EXTENDED = 0, 1, 2

#: a node within min_move of a point lies within this factor of min_move squared (with room
#: for the rounding of a square root)
DUPLICATE_BOUND = 1.0 + 1e-9

# counters of grow_straight
N, DRAWN, SKIPPED_COUNT, REACHED_COUNT, FAILED, DIVERGED = range(6)


@jit
def grow_straight(
    m, index, live, live_node, use_live, skip, states, parents, rewards, terminal, counters, targets, at, n_stop, draws
):  # pragma: no cover - compiled
    """Algorithm 2, one sample at a time, for a straight-line model (``planar.StraightLineModel``).

    Takes samples ``targets[at:]`` in order until the tree has ``n_stop`` nodes or ``draws``
    samples are drawn. The tree's arrays, both indexes (every node; the live nodes, when
    ``use_live``) and ``counters`` (n, drawn, skipped, reached, failed, diverged) are updated in
    place. Returns the position in ``targets`` of the next sample to take.
    """
    mm = m[0][1]
    stack = np.empty(2 * kdtree.MAX_DEPTH + 2, dtype=np.int64)
    bounds = np.empty(2 * kdtree.MAX_DEPTH + 2)
    end = np.empty(2)
    near = np.empty(m[9].shape[0], dtype=np.bool_)
    n = counters[N]
    i = at
    while i < targets.shape[0] and n < n_stop and counters[DRAWN] < draws:
        t = targets[i]
        i += 1
        counters[DRAWN] += 1
        sq, source = kdtree.nearest_one_inline(index, t, np.inf, -1, stack, bounds)
        if math.sqrt(sq) < mm:
            counters[REACHED_COUNT] += 1
            continue
        if terminal[source] != 0:
            if skip:
                counters[SKIPPED_COUNT] += 1
                continue
            _, hit = kdtree.nearest_one_inline(live, t, np.inf, -1, stack, bounds)
            source = live_node[hit]
        code, valid, diverged = planar.extend_one(m, states[source, 0], states[source, 1], t[0], t[1], end, near)
        if diverged:
            counters[DIVERGED] += 1
        if not valid:
            counters[FAILED] += 1
            continue
        # a duplicate: some node with sqrt(dist2) < mm (searched no farther than about mm)
        sq, hit = kdtree.nearest_one_inline(index, end, mm * mm * DUPLICATE_BOUND, -1, stack, bounds)
        if hit >= 0 and math.sqrt(sq) < mm:
            counters[FAILED] += 1
            continue
        states[n, 0], states[n, 1] = end[0], end[1]
        parents[n] = source
        rewards[n] = m[13][code]
        terminal[n] = code
        kdtree.add_one_inline(index, end)
        if use_live and code == 0:
            live_node[live.meta[kdtree.N]] = n
            kdtree.add_one_inline(live, end)
        n += 1
        counters[N] = n
    return i


@jit
def _same(a, b):  # pragma: no cover - compiled
    for k in range(a.shape[0]):
        if a[k] != b[k]:
            return False
    return True


@jit
def _steer(source, target, step, period, wrapped, out):  # pragma: no cover - compiled
    """out = the point at most ``step`` from source toward target (the short way on wrapped axes)."""
    d = source.shape[0]
    sq = 0.0
    for k in range(d):
        diff = target[k] - source[k]
        if wrapped[k]:
            diff = diff - period[k] * math.floor(diff / period[k] + 0.5)
        out[k] = diff
        sq += diff * diff
    dist = math.sqrt(sq)
    scale = step / dist if dist > step else 1.0
    for k in range(d):
        out[k] = source[k] + out[k] * scale


@jit
def settle_pass(
    index,
    live,
    live_node,
    use_live,
    skip,
    mm,
    predict,
    tree_states,
    tree_terminal,
    targets,
    t0_sq,
    t0_id,
    lt0_sq,
    lt0_id,
    simulated,
    sim_src,
    sim_end,
    sim_valid,
    sim_code,
    sim_end_sq,
    status,
    src_row,
    src_node,
    src_state,
    accepted,
    need,
    defer,
    node_end,
    first,
):  # pragma: no cover - compiled
    """Settle a round's samples ``first``, ``first + 1``, ... in order, as Algorithm 2 does.

    The tree T0 that the round started from is in ``index`` (its nearest node to every target:
    ``t0_sq``, ``t0_id``) and ``live``; the round's samples before ``first`` are settled. A
    sample's nearest node is T0's or an earlier sample's node (by brute force), its source
    that node (or, past a terminal one, the nearest live node, T0's from ``live``, cached in
    ``lt0_sq``, ``lt0_id`` where not NaN / -1). Where the sample's extension was simulated
    from that very source state (``simulated``, ``sim_src``), its outcome (``sim_valid``,
    ``sim_end`` whose T0 distance is ``sim_end_sq``, ``sim_code``) settles it: accepted unless
    invalid or within ``mm`` of a node. Otherwise ``need`` marks it, ``src_state`` holds the
    source, and the later samples are settled on a guess that the next pass checks: with
    ``predict`` > 0, that the sample adds a node ``predict`` from its source toward its target
    (``node_end``; a sample whose source is such a guessed node is marked ``defer``: it waits
    for the next pass instead of being simulated from a state that is only a guess); else that
    it adds nothing.

    Returns:
        The first sample that needs its extension simulated (every earlier one is settled for
        good, and it is not deferred), or -1 when none does (the whole round is settled).
    """
    r, d = targets.shape[0], targets.shape[1]
    stack = np.empty(2 * kdtree.MAX_DEPTH + 2, dtype=np.int64)
    bounds = np.empty(2 * kdtree.MAX_DEPTH + 2)
    period, wrapped = index.period, index.wrapped
    rows = np.empty(r, dtype=np.int64)  # the earlier samples that add a node (or may), in order
    guessed = np.zeros(r, dtype=np.bool_)  # a node that is only a guess (predict)
    count = 0
    for j in range(first):
        if accepted[j]:
            rows[count] = j
            count += 1
    first_need = -1
    for j in range(first, r):
        need[j] = False
        defer[j] = False
        accepted[j] = False
        t = targets[j]
        # the nearest node: T0's, or an earlier sample's (ids after T0's, in order)
        best_sq, best_row = t0_sq[j], -1
        for c in range(count):
            sq = kdtree.dist2(t, node_end[rows[c]], period, wrapped)
            if sq < best_sq:
                best_sq, best_row = sq, rows[c]
        if math.sqrt(best_sq) < mm:
            status[j] = REACHED
            continue
        code = tree_terminal[t0_id[j]]
        if best_row >= 0:
            code = 0 if guessed[best_row] else sim_code[best_row]
        s_row, s_node = best_row, t0_id[j]
        if code != 0:
            if skip:
                status[j] = SKIPPED
                continue
            if lt0_id[j] < 0:
                lt0_sq[j], hit = kdtree.nearest_one(live, t, np.inf, -1, stack, bounds)
                lt0_id[j] = live_node[hit]
            best_sq, s_row, s_node = lt0_sq[j], -1, lt0_id[j]
            for c in range(count):
                k = rows[c]
                if guessed[k] or sim_code[k] == 0:
                    sq = kdtree.dist2(t, node_end[k], period, wrapped)
                    if sq < best_sq:
                        best_sq, s_row = sq, k
        status[j] = EXTENDED
        src_row[j], src_node[j] = s_row, s_node
        source = tree_states[s_node] if s_row < 0 else node_end[s_row]
        for k in range(d):
            src_state[j, k] = source[k]
        if not (simulated[j] and _same(sim_src[j], source)) or (s_row >= 0 and guessed[s_row]):
            need[j] = True
            defer[j] = s_row >= 0 and guessed[s_row]
            if first_need < 0:
                first_need = j
            if predict > 0:
                _steer(source, t, predict, period, wrapped, node_end[j])
                guessed[j] = True
                rows[count] = j
                count += 1
            continue
        if not sim_valid[j]:
            continue
        end = sim_end[j]
        dup = math.sqrt(sim_end_sq[j]) < mm
        c = 0
        while not dup and c < count:
            dup = math.sqrt(kdtree.dist2(end, node_end[rows[c]], period, wrapped)) < mm
            c += 1
        if not dup:
            accepted[j] = True
            for k in range(d):
                node_end[j, k] = end[k]
            rows[count] = j
            count += 1
    return first_need
