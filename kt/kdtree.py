"""An incremental k-d tree with bucket leaves, compiled with numba.

Why: goal babbling queries the model once per step and inserts one sample per step. Rebuilding a
tree per query, or searching every sample, makes a step cost grow with the data. Here insertion
walks one root-to-leaf path and a query visits a few leaves, so a step costs about the same at
10^3 and at 10^6 stored samples (``make bench`` measures it).

Layout (plain arrays, so the exploration loop can be one compiled function):

- ``coords`` (capacity, dim): the points, indexed by insertion order ``0..n-1``.
- ``nxt`` (capacity,): per point, the next point of the same leaf (-1 ends the list).
- ``nodes`` (node_capacity, 7) int32: ``[dim, left, right, head, count, tail, flags]``;
  ``left == -1`` is a leaf holding ``count`` points in the list from ``head`` to ``tail``;
  otherwise points with ``coord[dim] < split`` live under ``left``. A leaf's list is in insertion
  order; ``flags`` marks a leaf whose points are all identical (``SAME``) and one whose list is
  out of index order (``UNSORTED``, after a rebuild).
- ``split`` (node_capacity, 1 + 2 dim): per node the split value (inner nodes), then the
  bounding box of the points below it, lower corner then upper corner.
- ``state`` (4,) int64: ``[n_points, n_nodes, max_depth, rebuild_depth]``.

Queries are exact. Equal distances are broken by the smaller index, so the answer does not depend
on the shape of the tree (a brute-force search with the same rule gives the same neighbours).
Clipped commands make exact duplicates (a corner of the joint limits is one position; goal
babbling sends hundreds of samples there): a leaf of identical points cannot split, so a query
reads only its first k active points, which are the best by the tie rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit

LEAF_SIZE = 12
STACK_SIZE = 256
N_POINTS, N_NODES, MAX_DEPTH, REBUILD_DEPTH = 0, 1, 2, 3
DIM, LEFT, RIGHT, HEAD, COUNT, TAIL, FLAGS = 0, 1, 2, 3, 4, 5, 6
SAME, UNSORTED = 1, 2
_SCRAMBLE = 2654435761  # a prime: i -> i * p mod n is a permutation for every n < p


def new_tree(capacity: int, dim: int):
    """Empty tree arrays for ``capacity`` points of dimension ``dim``."""
    capacity = max(int(capacity), 16)
    coords = np.zeros((capacity, dim))
    nxt = np.full(capacity, -1, dtype=np.int32)
    node_capacity = max(capacity // 2, 64)
    nodes = np.full((node_capacity, 7), -1, dtype=np.int32)
    nodes[0, COUNT] = 0
    nodes[0, FLAGS] = 1  # SAME: see _new_leaf
    split = np.zeros((node_capacity, 1 + 2 * dim))
    split[0, 1:1 + dim] = np.inf
    split[0, 1 + dim:] = -np.inf
    state = np.array([0, 1, 0, 48], dtype=np.int64)
    return coords, nxt, nodes, split, state


@njit(cache=True, inline="always")
def _widen(split, node, point_coords):
    """Grow a node's bounding box to hold one point."""
    dim = point_coords.shape[0]
    for c in range(dim):
        v = point_coords[c]
        if v < split[node, 1 + c]:
            split[node, 1 + c] = v
        if v > split[node, 1 + dim + c]:
            split[node, 1 + dim + c] = v


@njit(cache=True, inline="always")
def _box_distance(split, node, query):
    """Squared distance from ``query`` to the bounding box of node ``node``."""
    dim = query.shape[0]
    d2 = 0.0
    for c in range(dim):
        lo = split[node, 1 + c] - query[c]
        hi = query[c] - split[node, 1 + dim + c]
        if lo > 0.0:
            d2 += lo * lo
        elif hi > 0.0:
            d2 += hi * hi
    return d2


@njit(cache=True, inline="always")
def _new_leaf(nodes, split, node):
    nodes[node, DIM] = -1
    nodes[node, LEFT] = -1
    nodes[node, RIGHT] = -1
    nodes[node, HEAD] = -1
    nodes[node, COUNT] = 0
    nodes[node, TAIL] = -1
    nodes[node, FLAGS] = SAME  # no points yet: trivially all identical; _append keeps it true
    dim = (split.shape[1] - 1) // 2
    for c in range(dim):
        split[node, 1 + c] = np.inf
        split[node, 1 + dim + c] = -np.inf


@njit(cache=True, inline="always")
def _append(coords, nxt, nodes, split, node, point):
    """Put ``point`` at the end of a leaf's list, keeping its flags and box true."""
    _widen(split, node, coords[point])
    nxt[point] = -1
    tail = nodes[node, TAIL]
    if tail == -1:
        nodes[node, HEAD] = point
    else:
        nxt[tail] = point
        if point < tail:
            nodes[node, FLAGS] |= UNSORTED
        if nodes[node, FLAGS] & SAME:
            head = nodes[node, HEAD]
            for c in range(coords.shape[1]):
                if coords[point, c] != coords[head, c]:
                    nodes[node, FLAGS] &= ~SAME
                    break
    nodes[node, TAIL] = point
    nodes[node, COUNT] += 1


@njit(cache=True)
def _split_leaf(coords, nxt, nodes, split, state, node):
    """Split a full leaf at the median of its widest dimension; give up on duplicate points."""
    count = nodes[node, COUNT]
    if state[N_NODES] + 2 > nodes.shape[0]:
        return  # out of node space: the caller grows the arrays and the next insert splits
    dim = coords.shape[1]
    members = np.empty(count, dtype=np.int64)
    i = nodes[node, HEAD]
    for j in range(count):
        members[j] = i
        i = nxt[i]
    best_dim = -1
    best_spread = 0.0
    for c in range(dim):
        lo = coords[members[0], c]
        hi = lo
        for j in range(1, count):
            v = coords[members[j], c]
            lo = min(lo, v)
            hi = max(hi, v)
        if hi - lo > best_spread:
            best_spread = hi - lo
            best_dim = c
    if best_dim < 0:
        return  # all points equal (SAME): keep one large leaf, read k of it per query
    values = np.sort(coords[members, best_dim])
    value = values[count // 2]
    if value == values[0]:
        for j in range(count):
            if values[j] > values[0]:
                value = values[j]
                break
    left = state[N_NODES]
    right = left + 1
    state[N_NODES] += 2
    _new_leaf(nodes, split, left)
    _new_leaf(nodes, split, right)
    for j in range(count):
        p = members[j]
        _append(coords, nxt, nodes, split, left if coords[p, best_dim] < value else right, p)
    nodes[node, DIM] = best_dim
    nodes[node, LEFT] = left
    nodes[node, RIGHT] = right
    nodes[node, HEAD] = -1
    nodes[node, COUNT] = 0
    nodes[node, TAIL] = -1
    nodes[node, FLAGS] = 0
    split[node, 0] = value


@njit(cache=True)
def _descend_and_add(coords, nxt, nodes, split, state, point):
    node = 0
    depth = 0
    while nodes[node, LEFT] != -1:
        _widen(split, node, coords[point])
        if coords[point, nodes[node, DIM]] < split[node, 0]:
            node = nodes[node, LEFT]
        else:
            node = nodes[node, RIGHT]
        depth += 1
    was_same = nodes[node, FLAGS] & SAME
    _append(coords, nxt, nodes, split, node, point)
    count = nodes[node, COUNT]
    same = nodes[node, FLAGS] & SAME
    # Split a full leaf, unless its points are all identical; a leaf of duplicates splits as soon
    # as a different point joins it; and every doubling retries (a split can fail for lack of
    # node space, which the caller then grows).
    full = count == LEAF_SIZE or (count > LEAF_SIZE and ((count & (count - 1)) == 0 or was_same))
    if full and not same:
        _split_leaf(coords, nxt, nodes, split, state, node)
        if nodes[node, LEFT] != -1:
            depth += 1
    if depth > state[MAX_DEPTH]:
        state[MAX_DEPTH] = depth


@njit(cache=True)
def _rebuild(coords, nxt, nodes, split, state):
    """Re-insert every point in a scrambled order; restores O(log n) depth after sorted input."""
    n = state[N_POINTS]
    _new_leaf(nodes, split, 0)
    state[N_NODES] = 1
    state[MAX_DEPTH] = 0
    for j in range(n):
        _descend_and_add(coords, nxt, nodes, split, state, (j * _SCRAMBLE) % n)


@njit(cache=True)
def insert(coords, nxt, nodes, split, state, point):
    """Add point ``point`` (its row of ``coords`` must be filled, ``point == n``) to the tree."""
    _descend_and_add(coords, nxt, nodes, split, state, point)
    state[N_POINTS] = point + 1
    if state[MAX_DEPTH] > state[REBUILD_DEPTH]:
        _rebuild(coords, nxt, nodes, split, state)
        # A balanced tree of n points has depth about log2(n / LEAF_SIZE); allow four times that.
        limit = max(48, 4 * int(np.log2(state[N_POINTS] + 1)) + 16, state[MAX_DEPTH] + 8)
        state[REBUILD_DEPTH] = min(limit, STACK_SIZE // 2 - 4)  # knn pushes two nodes a level


def new_stack(dim: int):
    """Work arrays for ``knn``: node indices and, per entry, the squared distance from the query
    to the node's box (column 0; the other columns are spare)."""
    return np.empty(STACK_SIZE, dtype=np.int64), np.empty((STACK_SIZE, dim + 1))


@njit(cache=True)
def knn(coords, active, nxt, nodes, split, query, k, stack_node, stack_box, best_d2, best_i):
    """The k nearest active points to ``query``: fills ``best_d2``/``best_i`` sorted, returns how many.

    ``active[i] == 0`` hides point i. Ties in distance go to the smaller index. A subtree is
    skipped when the distance from the query to the bounding box of its points exceeds the k-th
    best distance. Boxes of points, not cells of space: a goal outside the workspace would
    otherwise reach every cell along the workspace's edge (about sqrt(n) of them).
    """
    dim = coords.shape[1]
    found = 0
    stack_node[0] = 0
    stack_box[0, 0] = _box_distance(split, 0, query)
    top = 1
    while top > 0:
        top -= 1
        node = stack_node[top]
        if found == k and stack_box[top, 0] > best_d2[k - 1]:
            continue
        while nodes[node, LEFT] != -1:
            left = nodes[node, LEFT]
            right = nodes[node, RIGHT]
            d_left = _box_distance(split, left, query)
            d_right = _box_distance(split, right, query)
            if d_left <= d_right:
                near, far, d_near, d_far = left, right, d_left, d_right
            else:
                near, far, d_near, d_far = right, left, d_right, d_left
            if found < k or d_far <= best_d2[k - 1]:
                stack_node[top] = far
                stack_box[top, 0] = d_far
                top += 1
            if found == k and d_near > best_d2[k - 1]:
                node = -1
                break
            node = near
        if node == -1:
            continue
        # In a leaf of identical points listed in index order, only the first k active can win.
        budget = k if nodes[node, FLAGS] == SAME else -1
        p = nodes[node, HEAD]
        while p != -1 and budget != 0:
            if active[p]:
                budget -= 1
                d2 = 0.0
                for c in range(dim):
                    delta = coords[p, c] - query[c]
                    d2 += delta * delta
                if found < k or d2 < best_d2[k - 1] or (d2 == best_d2[k - 1] and p < best_i[k - 1]):
                    j = found if found < k else k - 1
                    while j > 0 and (best_d2[j - 1] > d2 or (best_d2[j - 1] == d2 and best_i[j - 1] > p)):
                        best_d2[j] = best_d2[j - 1]
                        best_i[j] = best_i[j - 1]
                        j -= 1
                    best_d2[j] = d2
                    best_i[j] = p
                    if found < k:
                        found += 1
            p = nxt[p]
    return found


@njit(cache=True)
def within(coords, active, nxt, nodes, split, query, radius, stack_node, out):
    """Indices of active points within ``radius`` of ``query`` into ``out``; returns how many.

    Stops when ``out`` is full.
    """
    dim = coords.shape[1]
    r2 = radius * radius
    count = 0
    stack_node[0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack_node[top]
        while nodes[node, LEFT] != -1:
            diff = query[nodes[node, DIM]] - split[node, 0]
            if diff < 0.0:
                near = nodes[node, LEFT]
                far = nodes[node, RIGHT]
            else:
                near = nodes[node, RIGHT]
                far = nodes[node, LEFT]
            if diff * diff <= r2:
                stack_node[top] = far
                top += 1
            node = near
        p = nodes[node, HEAD]
        while p != -1:
            if active[p]:
                d2 = 0.0
                for c in range(dim):
                    delta = coords[p, c] - query[c]
                    d2 += delta * delta
                if d2 <= r2:
                    if count == out.shape[0]:
                        return count
                    out[count] = p
                    count += 1
            p = nxt[p]
    return count
