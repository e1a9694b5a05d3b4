"""An incremental k-d tree with bucket leaves, compiled with numba.

Why: goal babbling queries the model once per step and inserts one sample per step. Rebuilding a
tree per query, or searching every sample, makes a step cost grow with the data. Here insertion
walks one root-to-leaf path and a query visits a few leaves: a step's cost grows with the depth
of the tree and with cache misses, not with the number of samples searched (``make bench``
measures it at 10^3 to 10^6 samples).

A tree is a tuple of plain arrays and one tuple of ints, so the exploration loop can be one
compiled function: ``tree = (coords, bxy, bid, nodes, split, state, axes)``.

- ``coords`` (capacity, dim): the points, indexed by insertion order ``0..n-1`` (the caller
  fills row ``n`` before ``insert(tree, n)``).
- ``bxy`` (block_capacity, LEAF_SIZE, dim) and ``bid`` (block_capacity, LEAF_SIZE + 1) int32:
  the leaves' points, copied into fixed blocks of ``LEAF_SIZE`` slots (``bxy`` the coordinates,
  ``bid`` the point indices; column ``LEAF_SIZE`` of ``bid`` links the next block of the same
  leaf, or the next free block). A query reads a leaf as a few contiguous cache lines instead of
  chasing points scattered over the whole ``coords`` array (a cache miss per point at 10^6).
- ``nodes`` (node_capacity, 7) int32: ``[dim, left, right, head, count, tail, flags]``;
  ``left == -1`` is a leaf holding ``count`` points in the blocks from ``head`` to ``tail``;
  otherwise points with ``coord[dim] < split`` live under ``left``. A leaf's points are in
  insertion order; ``flags`` marks a leaf whose points are all identical (``SAME``) and one whose
  points are out of index order (``UNSORTED``, after a rebuild).
- ``split`` (node_capacity, 1 + 2 dim + 6): per node the split value (inner nodes), the bounding
  box of the points below it (lower corner, upper corner), and an oriented box of their
  projections on the plane of the first two coordinates, ``(x, y)`` (``(x, 0)`` for points of one
  dimension): ``[cos, sin, u_lo, w_lo, u_hi, w_hi]`` with ``u = cos x + sin y`` and
  ``w = cos y - sin x``, its axes the principal axes of the node's first points (fixed when the
  node is made; later points only widen it).
- ``state`` (7,) int64: ``[n_points, n_nodes, max_depth, rebuild_depth, n_blocks, free_block,
  free_nodes]``: ``max_depth`` is the deepest leaf made since the last rebuild of the whole tree
  (a subtree's rebuild does not lower it); a path deeper than ``rebuild_depth`` is rebuilt
  (``_rebalance``). ``n_nodes`` and ``n_blocks`` count the rows ever used; a rebuilt subtree's nodes
  go on a free list of pairs (a node's children are always rows ``left, left + 1``) linked through
  ``head``, its blocks on the free list of blocks.
- ``axes``: the tuple ``(0, ..., dim - 1)``. Its length is part of the tree's type, so every
  kernel compiles for its dimension and the loops over coordinates unroll (faster than reading
  the dimension from an array's shape; a dispatch on the dimension inside ``knn`` was slower).

Queries are exact. Equal distances are broken by the smaller index, so the answer does not depend
on the shape of the tree (a brute-force search with the same rule gives the same neighbours).
Clipped commands make exact duplicates (a corner of the joint limits is one position; goal
babbling sends hundreds of samples there): a leaf of identical points cannot split, so a query
reads only its first k active points, which are the best by the tie rule.

Why the oriented box: a goal outside the workspace has its nearest samples on the boundary,
which clipping to the joint limits makes a curve densely covered by samples. An axis-aligned box
around a piece of a slanted curve reaches out from it by about half its length, so a far query
cannot rule out the boxes of about sqrt(n) pieces near its nearest point; a box aligned with the
piece is only as thick as the piece is curved, and a far query reads a handful of leaves. Both
boxes are kept for every node, with no branch on the dimension: a branch in the bound made the
search twice as slow.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kt.numba_cache import lock_index
from kt.threads import split_rows

lock_index()  # before any kernel is compiled or loaded (kt/numba_cache.py says why)

# Points a leaf holds before it splits, and slots per block. Larger leaves mean fewer levels to
# walk; on the bench's step sweep 24 to 48 time alike at 10^6 samples and 12 is slower.
LEAF_SIZE = 32
STACK_SIZE = 256
N_POINTS, N_NODES, MAX_DEPTH, REBUILD_DEPTH, N_BLOCKS, FREE, FREE_NODES = 0, 1, 2, 3, 4, 5, 6
DIM, LEFT, RIGHT, HEAD, COUNT, TAIL, FLAGS = 0, 1, 2, 3, 4, 5, 6
SAME, UNSORTED = 1, 2
NEXT = LEAF_SIZE  # column of ``bid`` that links blocks
# splitmix64 (Steele, Lea and Flood 2014), seeding a fixed shuffle of a rebuild's points.
_GOLDEN, _MIX1, _MIX2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_ROUNDING = 1e-12  # oriented-box gaps shrink by this much per unit of coordinate (see _slack)


def split_width(dim: int) -> int:
    """Columns of ``split``: split value, axis-aligned box, oriented box in the first plane."""
    return 1 + 2 * dim + 6


def block_capacity(capacity: int, node_capacity: int) -> int:
    """Blocks that can never run out: every non-empty leaf holds at most one partly filled block
    and leaves are at most half the nodes, so ``leaves + points / LEAF_SIZE`` bounds the blocks."""
    return node_capacity // 2 + capacity // LEAF_SIZE + 64


def new_tree(capacity: int, dim: int):
    """An empty tree ``(coords, bxy, bid, nodes, split, state, axes)`` for ``capacity`` points."""
    capacity = max(int(capacity), 16)
    node_capacity = max(capacity // 2, 64)
    blocks = block_capacity(capacity, node_capacity)
    coords = np.zeros((capacity, dim))
    bxy = np.zeros((blocks, LEAF_SIZE, dim))
    bid = np.zeros((blocks, LEAF_SIZE + 1), dtype=np.int32)
    nodes, split = _node_rows(node_capacity, dim)
    state = np.array([0, 1, 0, 48, 0, -1, -1], dtype=np.int64)
    _new_leaf(nodes, split, 0, dim)
    return coords, bxy, bid, nodes, split, state, tuple(range(dim))


def grown(tree, capacity: int, node_capacity: int):
    """The same tree in arrays with room for ``capacity`` points and ``node_capacity`` nodes.

    New rows are zeros from ``np.zeros`` (pages the process touches only when it fills them), and
    only the rows in use are copied, so reserved room costs address space, not resident memory.
    """
    coords, bxy, bid, nodes, split, state, axes = tree
    n, n_nodes, n_blocks = int(state[N_POINTS]), int(state[N_NODES]), int(state[N_BLOCKS])
    capacity = max(capacity, coords.shape[0])
    node_capacity = max(node_capacity, nodes.shape[0])
    blocks = max(block_capacity(capacity, node_capacity), bxy.shape[0])
    if node_capacity != nodes.shape[0]:
        new_nodes, new_split = _node_rows(node_capacity, coords.shape[1])
        new_nodes[:n_nodes] = nodes[:n_nodes]
        new_split[:n_nodes] = split[:n_nodes]
        nodes, split = new_nodes, new_split
    return (_copy_rows(coords, capacity, n), _copy_rows(bxy, blocks, n_blocks),
            _copy_rows(bid, blocks, n_blocks), nodes, split, state, axes)


def _node_rows(node_capacity: int, dim: int):
    """``nodes`` and ``split`` as two views of one buffer, a node's fields and boxes side by side.

    A query reads a child's boxes and then, going down, the same child's links: in one row of
    whole cache lines (128 bytes in two dimensions) that is one memory access, not two.
    """
    width = split_width(dim)
    row = -(-(4 * 8 + 8 * width) // 64) * 64  # 7 int32 fields padded to 32 bytes, then the floats
    buffer = np.zeros(node_capacity * row + 64, dtype=np.uint8)
    start = -buffer.ctypes.data % 64  # rows on cache-line boundaries
    nodes = np.ndarray((node_capacity, 7), dtype=np.int32, buffer=buffer, offset=start,
                       strides=(row, 4))
    split = np.ndarray((node_capacity, width), dtype=np.float64, buffer=buffer, offset=start + 32,
                       strides=(row, 8))
    return nodes, split


def _copy_rows(array, rows, used):
    if rows == array.shape[0]:
        return array
    out = np.zeros((rows,) + array.shape[1:], dtype=array.dtype)
    out[:used] = array[:used]
    return out


# ----------------------------------------------------------------------------- boxes
@njit(cache=True, inline="always")
def _plane(point, dim):
    """A point's coordinates in its first plane: ``(p0, p1)``, or ``(p0, 0)`` in one dimension."""
    return point[0], point[min(1, dim - 1)] * (dim > 1)


@njit(cache=True, inline="always")
def _plane_of(points, row, dim):
    """``_plane`` of row ``row`` of ``points`` (no view: a view made per call costs a reference
    count, in a loop that is most of the work)."""
    return points[row, 0], points[row, min(1, dim - 1)] * (dim > 1)


@njit(cache=True, inline="always")
def _widen(split, node, points, row, dim):
    """Grow a node's boxes to hold one point, row ``row`` of ``points``."""
    for c in range(dim):
        v = points[row, c]
        if v < split[node, 1 + c]:
            split[node, 1 + c] = v
        if v > split[node, 1 + dim + c]:
            split[node, 1 + dim + c] = v
    r = 1 + 2 * dim
    x, y = _plane_of(points, row, dim)
    cos, sin = split[node, r], split[node, r + 1]
    u = cos * x + sin * y
    w = cos * y - sin * x
    if u < split[node, r + 2]:
        split[node, r + 2] = u
    if w < split[node, r + 3]:
        split[node, r + 3] = w
    if u > split[node, r + 4]:
        split[node, r + 4] = u
    if w > split[node, r + 5]:
        split[node, r + 5] = w


@njit(cache=True, inline="always")
def _box_bound(split, node, query, dim):
    """The squared distance from ``query`` to the axis-aligned box of the points below ``node``.

    Exact in floating point: a rounded difference to the box cannot exceed the rounded difference
    to a point inside it, so the bound never exceeds a point's computed squared distance.
    """
    d2 = 0.0
    for c in range(dim):
        # At most one of the two is positive (an empty box, +-inf, gives inf either way).
        gap = max(split[node, 1 + c] - query[c], query[c] - split[node, 1 + dim + c], 0.0)
        d2 += gap * gap
    return d2


@njit(cache=True, inline="always")
def _slack(split, query, dim):
    """How much the oriented gaps of every node shrink for ``query``: ``_ROUNDING`` times the
    magnitudes involved (the query's, and at most four times the largest point's, which the
    root's box bounds). Rotating rounds by a few units in the last place of these magnitudes,
    orders of magnitude less, so an oriented bound never exceeds a point's computed squared
    distance and the search stays exact."""
    x, y = _plane(query, dim)
    extent = 0.0
    for c in range(min(dim, 2)):
        extent += max(abs(split[0, 1 + c]), abs(split[0, 1 + dim + c]))
    return _ROUNDING * (1.0 + abs(x) + abs(y) + 4.0 * extent)


@njit(cache=True, inline="always")
def _oriented_bound(split, node, x, y, slack, dim):
    """A lower bound on the squared distance from the query, ``(x, y)`` in its first plane, to the
    oriented box of ``node``, its gaps shrunk by ``slack`` (``_slack``)."""
    r = 1 + 2 * dim
    cos, sin = split[node, r], split[node, r + 1]
    u_lo, w_lo, u_hi, w_hi = split[node, r + 2], split[node, r + 3], split[node, r + 4], split[node, r + 5]
    u = cos * x + sin * y
    w = cos * y - sin * x
    gap_u = max(max(u_lo - u, u - u_hi) - slack, 0.0)
    gap_w = max(max(w_lo - w, w - w_hi) - slack, 0.0)
    return gap_u * gap_u + gap_w * gap_w


@njit(cache=True, inline="always")
def _bound(split, node, query, x, y, slack, dim):
    """A lower bound on the squared distance from ``query`` to any point below ``node``: the
    distance to its axis-aligned box or to its oriented box, whichever is larger."""
    return max(_box_bound(split, node, query, dim), _oriented_bound(split, node, x, y, slack, dim))


@njit(cache=True, inline="always")
def _offer(best_d2, best_i, row, found, k, d2, p):
    """Put point ``p`` at squared distance ``d2`` into the sorted k best of row ``row`` if it
    belongs there (ties to the smaller index); returns the new count."""
    if found == k and (d2 > best_d2[row, k - 1] or (d2 == best_d2[row, k - 1] and p > best_i[row, k - 1])):
        return found
    i = found if found < k else k - 1
    while i > 0 and (best_d2[row, i - 1] > d2 or (best_d2[row, i - 1] == d2 and best_i[row, i - 1] > p)):
        best_d2[row, i] = best_d2[row, i - 1]
        best_i[row, i] = best_i[row, i - 1]
        i -= 1
    best_d2[row, i] = d2
    best_i[row, i] = p
    return found + 1 if found < k else k


@njit(cache=True)
def _orient(split, node, points, dim_split, value, side):
    """Align a new (empty) leaf's oriented box with the principal axes of its points; the appends
    that follow widen the box to them.

    The leaf's points are the rows of ``points`` on ``side`` of the split (``side`` is whether
    ``points[j, dim_split] < value``). The axes come from the 2 x 2 covariance in closed form.
    """
    r = 1 + 2 * points.shape[1]
    m = 0
    mx = 0.0
    my = 0.0
    for j in range(points.shape[0]):
        if (points[j, dim_split] < value) == side:
            x, y = _plane_of(points, j, points.shape[1])
            mx += x
            my += y
            m += 1
    mx /= max(m, 1)
    my /= max(m, 1)
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for j in range(points.shape[0]):
        if (points[j, dim_split] < value) == side:
            x, y = _plane_of(points, j, points.shape[1])
            sxx += (x - mx) * (x - mx)
            syy += (y - my) * (y - my)
            sxy += (x - mx) * (y - my)
    # The major axis is at angle t with tan(2t) = 2 sxy / (sxx - syy): half-angle formulas.
    a, b = sxx - syy, 2.0 * sxy
    h = np.hypot(a, b)
    cos, sin = 1.0, 0.0
    if h > 0.0:
        cos = np.sqrt(0.5 * (1.0 + a / h))
        sin = np.sqrt(max(0.5 * (1.0 - a / h), 0.0))
        if b < 0.0:
            sin = -sin
    split[node, r] = cos
    split[node, r + 1] = sin


# ----------------------------------------------------------------------------- blocks and leaves
@njit(cache=True, inline="always")
def _take_block(bid, state):
    block = state[FREE]
    if block != -1:
        state[FREE] = bid[block, NEXT]
    else:
        block = state[N_BLOCKS]
        state[N_BLOCKS] += 1
    bid[block, NEXT] = -1
    return block


@njit(cache=True, inline="always")
def _take_nodes(nodes, state):
    """Two free node rows ``left, left + 1`` (a pair a rebuilt subtree left, else new rows);
    the caller has checked that there is room (``_room_for_nodes``)."""
    pair = state[FREE_NODES]
    if pair != -1:
        state[FREE_NODES] = nodes[pair, HEAD]
        return pair
    state[N_NODES] += 2
    return state[N_NODES] - 2


@njit(cache=True, inline="always")
def _room_for_nodes(nodes, state):
    return state[FREE_NODES] != -1 or state[N_NODES] + 2 <= nodes.shape[0]


@njit(cache=True, inline="always")
def _new_leaf(nodes, split, node, dim):
    nodes[node, DIM] = -1
    nodes[node, LEFT] = -1
    nodes[node, RIGHT] = -1
    nodes[node, HEAD] = -1
    nodes[node, COUNT] = 0
    nodes[node, TAIL] = -1
    nodes[node, FLAGS] = SAME  # no points yet: trivially all identical; _append keeps it true
    for c in range(dim):
        split[node, 1 + c] = np.inf
        split[node, 1 + dim + c] = -np.inf
    r = 1 + 2 * dim
    split[node, r] = 1.0
    split[node, r + 1] = 0.0
    split[node, r + 2] = np.inf
    split[node, r + 3] = np.inf
    split[node, r + 4] = -np.inf
    split[node, r + 5] = -np.inf


@njit(cache=True, inline="always")
def _append(bxy, bid, nodes, split, state, node, point, points, row, dim):
    """Put point ``point`` (coordinates: row ``row`` of ``points``) at the end of a leaf, keeping
    its flags and boxes true."""
    _widen(split, node, points, row, dim)
    count = nodes[node, COUNT]
    slot = count % LEAF_SIZE
    tail = nodes[node, TAIL]
    if count > 0:
        if point < bid[tail, (count - 1) % LEAF_SIZE]:
            nodes[node, FLAGS] |= UNSORTED
        if nodes[node, FLAGS] & SAME:
            head = nodes[node, HEAD]
            for c in range(dim):
                if points[row, c] != bxy[head, 0, c]:
                    nodes[node, FLAGS] &= ~SAME
                    break
    if count == 0:
        tail = _take_block(bid, state)
        nodes[node, HEAD] = tail
        nodes[node, TAIL] = tail
    elif slot == 0:
        block = _take_block(bid, state)
        bid[tail, NEXT] = block
        tail = block
        nodes[node, TAIL] = tail
    for c in range(dim):
        bxy[tail, slot, c] = points[row, c]
    bid[tail, slot] = point
    nodes[node, COUNT] = count + 1


@njit(cache=True)
def _split_leaf(bxy, bid, nodes, split, state, node):
    """Split a full leaf at the median of its widest dimension; give up on duplicate points."""
    count = nodes[node, COUNT]
    if not _room_for_nodes(nodes, state):
        return  # out of node space: the caller grows the arrays and the next insert splits
    dim = bxy.shape[2]
    members = np.empty(count, dtype=np.int64)
    points = np.empty((count, dim))  # from the blocks: no reads scattered over ``coords``
    block = nodes[node, HEAD]
    for j in range(count):
        slot = j % LEAF_SIZE
        members[j] = bid[block, slot]
        for c in range(dim):
            points[j, c] = bxy[block, slot, c]
        if slot == LEAF_SIZE - 1:
            block = bid[block, NEXT]
    best_dim = -1
    best_spread = 0.0
    for c in range(dim):
        lo = points[0, c]
        hi = lo
        for j in range(1, count):
            lo = min(lo, points[j, c])
            hi = max(hi, points[j, c])
        if hi - lo > best_spread:
            best_spread = hi - lo
            best_dim = c
    if best_dim < 0:
        return  # all points equal (SAME): keep one large leaf, read k of it per query
    values = np.sort(points[:, best_dim])
    value = values[count // 2]
    if value == values[0]:
        for j in range(count):
            if values[j] > values[0]:
                value = values[j]
                break
    # Free the leaf's blocks before its children take theirs (block_capacity counts on it).
    block = nodes[node, HEAD]
    while block != -1:
        following = bid[block, NEXT]
        bid[block, NEXT] = state[FREE]
        state[FREE] = block
        block = following
    left = _take_nodes(nodes, state)
    right = left + 1
    _new_leaf(nodes, split, left, dim)
    _new_leaf(nodes, split, right, dim)
    for side in range(2):  # one compiled _orient for both children (see _descend_and_add)
        _orient(split, left + side, points, np.int64(best_dim), value, side == 0)
    for j in range(count):
        child = left if points[j, best_dim] < value else right
        _append(bxy, bid, nodes, split, state, child, members[j], points, j, dim)
    nodes[node, DIM] = best_dim
    nodes[node, LEFT] = left
    nodes[node, RIGHT] = right
    nodes[node, HEAD] = -1
    nodes[node, COUNT] = 0
    nodes[node, TAIL] = -1
    nodes[node, FLAGS] = 0
    split[node, 0] = value


@njit(cache=True)
def _descend_and_add(coords, bxy, bid, nodes, split, state, point, axes, node, depth):
    """Add ``point`` below ``node`` (at ``depth``); returns the depth of the leaf it joined (or of
    the two new leaves if that leaf split).

    Callers pass the root as ``np.int64(0)``: numba compiles a kernel anew for each literal
    argument (a ``0`` typed ``Literal[int](0)``, an omitted default another signature), and each
    signature of this one costs seconds of a first run's compiling."""
    dim = len(axes)
    while nodes[node, LEFT] != -1:
        _widen(split, node, coords, point, dim)
        if coords[point, nodes[node, DIM]] < split[node, 0]:
            node = nodes[node, LEFT]
        else:
            node = nodes[node, RIGHT]
        depth += 1
    was_same = nodes[node, FLAGS] & SAME
    _append(bxy, bid, nodes, split, state, node, point, coords, point, dim)
    count = nodes[node, COUNT]
    same = nodes[node, FLAGS] & SAME
    # Split a full leaf, unless its points are all identical; a leaf of duplicates splits as soon
    # as a different point joins it; and every doubling retries (a split can fail for lack of
    # node space, which the caller then grows).
    full = count == LEAF_SIZE or (count > LEAF_SIZE and ((count & (count - 1)) == 0 or was_same))
    if full and not same:
        _split_leaf(bxy, bid, nodes, split, state, node)
        if nodes[node, LEFT] != -1:
            depth += 1
    if depth > state[MAX_DEPTH]:
        state[MAX_DEPTH] = depth
    return depth


@njit(cache=True)
def _shuffled(n):
    """A fixed pseudo-random permutation of ``0..n-1`` (Fisher-Yates over splitmix64). Not
    ``j * p mod n``: for the n with ``p mod n`` near 0 or n (4196, 7901, ...) that is the identity
    or the reversal, and a rebuild of sorted input built a tree n / 16 levels deep."""
    order = np.arange(n)
    state = _GOLDEN
    for i in range(n - 1, 0, -1):
        state += _GOLDEN
        z = (state ^ (state >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
        z ^= z >> np.uint64(31)
        j = np.int64(z % np.uint64(i + 1))
        order[i], order[j] = order[j], order[i]
    return order


@njit(cache=True)
def _rebuild(coords, bxy, bid, nodes, split, state, axes):
    """Re-insert every point in a shuffled order, the whole tree anew from its arrays' first rows."""
    n = state[N_POINTS]
    _new_leaf(nodes, split, 0, coords.shape[1])
    state[N_NODES] = 1
    state[MAX_DEPTH] = 0
    state[N_BLOCKS] = 0
    state[FREE] = -1
    state[FREE_NODES] = -1
    for j in _shuffled(n):
        _descend_and_add(coords, bxy, bid, nodes, split, state, j, axes, np.int64(0), np.int64(0))
    if state[MAX_DEPTH] > STACK_SIZE // 2 - 4:  # the queries' stacks (and the walk below) hold
        raise RuntimeError("k-d tree: a rebuild left the tree deeper than its search stack")
    _sort_duplicate_leaves(bid, nodes, np.int64(0))


@njit(cache=True)
def _sort_duplicate_leaves(bid, nodes, top):
    """Put the leaves of identical points below ``top`` back in index order after a rebuild, so
    a query reads k of such a leaf (the first k are the best by the tie rule), not all of it."""
    stack = np.empty(STACK_SIZE, dtype=np.int64)
    stack[0], size = top, 1
    while size:
        size -= 1
        node = stack[size]
        if nodes[node, LEFT] != -1:
            stack[size], stack[size + 1] = nodes[node, LEFT], nodes[node, RIGHT]
            size += 2
        elif nodes[node, FLAGS] == SAME | UNSORTED:
            _sort_leaf_ids(bid, nodes, node)


@njit(cache=True)
def _sort_leaf_ids(bid, nodes, node):
    """Sort the point indices of a leaf of identical points (their coordinates are all alike)."""
    count = nodes[node, COUNT]
    ids = np.empty(count, dtype=np.int32)
    block, seen = nodes[node, HEAD], 0
    while block != -1:
        for j in range(min(count - seen, LEAF_SIZE)):
            ids[seen + j] = bid[block, j]
        seen += min(count - seen, LEAF_SIZE)
        block = bid[block, NEXT]
    ids.sort()
    block, seen = nodes[node, HEAD], 0
    while block != -1:
        for j in range(min(count - seen, LEAF_SIZE)):
            bid[block, j] = ids[seen + j]
        seen += min(count - seen, LEAF_SIZE)
        block = bid[block, NEXT]
    nodes[node, FLAGS] = SAME


@njit(cache=True)
def _points_below(nodes, top):
    """How many points the leaves below ``top`` hold."""
    stack = np.empty(STACK_SIZE, dtype=np.int64)
    stack[0], size, total = top, 1, 0
    while size:
        size -= 1
        node = stack[size]
        if nodes[node, LEFT] != -1:
            stack[size], stack[size + 1] = nodes[node, LEFT], nodes[node, RIGHT]
            size += 2
        else:
            total += nodes[node, COUNT]
    return total


@njit(cache=True)
def _rebuild_below(coords, bxy, bid, nodes, split, state, axes, top, depth, count):
    """Re-insert the ``count`` points below ``top`` (at ``depth``) in a shuffled order into a
    subtree grown anew from ``top``; its old nodes and blocks go on the free lists. The boxes of
    ``top`` come out the same (the same points), those above it stay true. Returns the depth of
    the deepest new leaf."""
    ids = np.empty(count, dtype=np.int64)
    pairs = np.empty(count, dtype=np.int64)  # one per inner node; leaves are never empty
    stack = np.empty(STACK_SIZE, dtype=np.int64)
    stack[0], size, seen, n_pairs = top, 1, 0, 0
    while size:  # first read everything: freeing a pair overwrites its head
        size -= 1
        node = stack[size]
        if nodes[node, LEFT] != -1:
            pairs[n_pairs] = nodes[node, LEFT]
            n_pairs += 1
            stack[size], stack[size + 1] = nodes[node, LEFT], nodes[node, RIGHT]
            size += 2
            continue
        block, left = nodes[node, HEAD], nodes[node, COUNT]
        while block != -1:
            for j in range(min(left, LEAF_SIZE)):
                ids[seen + j] = bid[block, j]
            seen += min(left, LEAF_SIZE)
            left -= min(left, LEAF_SIZE)
            following = bid[block, NEXT]
            bid[block, NEXT] = state[FREE]
            state[FREE] = block
            block = following
    for j in range(n_pairs):
        nodes[pairs[j], HEAD] = state[FREE_NODES]
        state[FREE_NODES] = pairs[j]
    dim = coords.shape[1]
    r = 1 + 2 * dim
    cos, sin = split[top, r], split[top, r + 1]  # top keeps its axes, not its extents
    _new_leaf(nodes, split, top, dim)
    split[top, r], split[top, r + 1] = cos, sin
    deepest = depth
    for j in _shuffled(count):
        deepest = max(deepest, _descend_and_add(coords, bxy, bid, nodes, split, state, ids[j], axes, top, depth))
    _sort_duplicate_leaves(bid, nodes, top)
    return deepest


@njit(cache=True)
def _rebalance(coords, bxy, bid, nodes, split, state, axes, point):
    """Bring the path to ``point``, deeper than the limit, back within it by rebuilding the
    smallest subtree on that path whose rebuild does so (a scapegoat: sorted input deepens one
    path, and rebuilding all of the tree there cost O(n) every thousand inserts: 2x10^5 points
    on a line took 9-15 s, scripts/sorted_input.py). Falls back to rebuilding the whole tree."""
    n = state[N_POINTS]
    # A balanced tree of n points has depth about log2(n / LEAF_SIZE); allow four times that. The
    # limit grows with n, so the path may be within the new one (then nothing is rebuilt).
    limit = min(max(48, 4 * int(np.log2(n + 1)) + 16), STACK_SIZE // 2 - 4)  # knn pushes two a level
    state[REBUILD_DEPTH] = limit
    path = np.empty(STACK_SIZE, dtype=np.int64)
    node, depth = 0, 0
    while nodes[node, LEFT] != -1:
        path[depth] = node
        depth += 1
        node = nodes[node, LEFT] if coords[point, nodes[node, DIM]] < split[node, 0] else nodes[node, RIGHT]
    if depth <= limit:
        return
    # Aim halfway between a balanced depth and the limit, so the next rebuild is far off.
    target = (limit + int(np.log2(n / LEAF_SIZE + 1)) + 1) // 2
    count, child = nodes[node, COUNT], node
    for level in range(depth - 1, 0, -1):
        top = path[level]
        sibling = nodes[top, RIGHT] if nodes[top, LEFT] == child else nodes[top, LEFT]
        count += _points_below(nodes, sibling)
        if level + int(np.log2(count / LEAF_SIZE + 1)) + 2 <= target:
            if _rebuild_below(coords, bxy, bid, nodes, split, state, axes, top, level, count) <= limit:
                return
            break  # the shuffled subtree came out too deep: rebuild all
        child = top
    _rebuild(coords, bxy, bid, nodes, split, state, axes)
    state[REBUILD_DEPTH] = min(max(limit, state[MAX_DEPTH] + 8), STACK_SIZE // 2 - 4)


@njit(cache=True)
def insert(tree, point):
    """Add point ``point`` (its row of ``coords`` must be filled, ``point == n``) to the tree."""
    coords, bxy, bid, nodes, split, state, axes = tree
    depth = _descend_and_add(coords, bxy, bid, nodes, split, state, point, axes, np.int64(0), np.int64(0))
    state[N_POINTS] = point + 1
    if depth > state[REBUILD_DEPTH]:
        _rebalance(coords, bxy, bid, nodes, split, state, axes, point)


# ----------------------------------------------------------------------------- queries
def new_stack(lanes: int = 1):
    """Work arrays for ``knn`` and ``within``, a row per lane: node indices and, per entry, the
    squared distance from the query to the node's boxes."""
    return np.empty((lanes, STACK_SIZE), dtype=np.int64), np.empty((lanes, STACK_SIZE))


@njit(cache=True)
def knn(tree, active, query, k, stack_node, stack_box, best_d2, best_i, row):
    """The k nearest active points to ``query``: fills row ``row`` of ``best_d2``/``best_i``
    (rows of k) sorted, returns how many. The stacks are ``new_stack()``'s (lane 0 is used).

    Rows and lanes, not one-dimensional arrays: a view made per call (``best_d2[r]``) costs a
    reference count, atomic, and the loops that call this are short.

    ``active[i] == 0`` hides point i. Ties in distance go to the smaller index. A subtree is
    skipped when its bound (``_bound``: the distance from the query to the boxes of its points)
    exceeds the k-th best distance. Boxes of points, not cells of space: a goal outside the
    workspace would otherwise reach every cell along the workspace's edge.
    """
    split, dim = tree[4], len(tree[6])
    slack = _slack(split, query, dim)
    x, y = _plane(query, dim)
    stack_node[0, 0] = 0
    stack_box[0, 0] = _bound(split, 0, query, x, y, slack, dim)
    return _search(tree, active, query, k, stack_node, stack_box, 0, best_d2, best_i, row, -1, 1,
                   slack, x, y, dim)


LANES = 4  # queries whose first descents knn_many interleaves


@njit(cache=True)
def knn_many(tree, active, queries, k, best_d2, best_i, found):
    """``knn`` for every row of ``queries`` into the rows of ``best_d2``, ``best_i``, ``found``
    (``knn_rows`` on all of them)."""
    knn_rows(tree, active, queries, k, best_d2, best_i, found, np.int64(0), queries.shape[0])


def knn_many_threaded(tree, active, queries, k, best_d2, best_i, found, threads=None):
    """``knn_many`` with the rows split over threads (``kt.threads.split_rows``): ``knn_rows``
    releases the GIL, the tree is only read and each thread writes its own rows, so the
    answers are the same."""
    split_rows(lambda start, stop: knn_rows(tree, active, queries, k, best_d2, best_i, found,
                                            start, stop), queries.shape[0], threads)


@njit(cache=True, nogil=True)
def knn_rows(tree, active, queries, k, best_d2, best_i, found, start, stop):
    """``knn`` for the rows ``start..stop-1`` of ``queries`` (independent: the tree does not
    change between them), into the same rows of ``best_d2``, ``best_i`` and ``found``, with the
    same answers. Runs without the GIL (``knn_many_threaded``).

    The first descents of ``LANES`` queries advance together, a level of each in turn: each
    level waits on the loads and the bound arithmetic of the one before, and the descents of
    other queries fill that wait (a fresh evaluation of 10^4 points: the ``eval`` rows of
    ``make bench``).
    """
    nodes, split, dim = tree[3], tree[4], len(tree[6])
    stack_node, stack_box = np.empty((LANES, STACK_SIZE), dtype=np.int64), np.empty((LANES, STACK_SIZE))
    node = np.zeros(LANES, dtype=np.int64)
    top = np.zeros(LANES, dtype=np.int64)
    slack = np.zeros(LANES)
    xs = np.zeros(LANES)
    ys = np.zeros(LANES)
    for first in range(start, stop, LANES):
        lanes = min(LANES, stop - first)
        for w in range(lanes):
            slack[w] = _slack(split, queries[first + w], dim)
            xs[w], ys[w] = _plane(queries[first + w], dim)
            node[w] = 0
            top[w] = 0
        descending = True
        while descending:
            descending = False
            for w in range(lanes):
                if nodes[node[w], LEFT] != -1:
                    node[w], top[w] = _descend_one(nodes, split, queries[first + w], xs[w], ys[w],
                                                   slack[w], dim, stack_node, stack_box, w,
                                                   node[w], top[w])
                    descending = True
        for w in range(lanes):
            r = first + w
            found[r] = _search(tree, active, queries[r], k, stack_node, stack_box, w, best_d2,
                               best_i, r, node[w], top[w], slack[w], xs[w], ys[w], dim)


@njit(cache=True, inline="always")
def _descend_one(nodes, split, query, x, y, slack, dim, stack_node, stack_box, lane, node, top):
    """One level of a first descent: on to the child with the nearer box, the other pushed at
    ``top`` of the lane's stack (while fewer than k points are known nothing can be skipped).
    Returns both anew."""
    left = nodes[node, LEFT]
    d_left = _bound(split, left, query, x, y, slack, dim)
    d_right = _bound(split, left + 1, query, x, y, slack, dim)
    if d_left <= d_right:
        stack_node[lane, top], stack_box[lane, top] = left + 1, d_right
        return left, top + 1
    stack_node[lane, top], stack_box[lane, top] = left, d_left
    return left + 1, top + 1


@njit(cache=True, inline="always")
def _scan_leaf(bxy, bid, active, query, k, nodes, node, found, best_d2, best_i, row, dim):
    """Offer the active points of leaf ``node`` to the k best of row ``row``; returns the new
    count."""
    block = nodes[node, HEAD]
    left_in_leaf = nodes[node, COUNT]
    # In a leaf of identical points listed in index order, only the first k active can win.
    budget = k if nodes[node, FLAGS] == SAME else -1
    while block != -1 and budget != 0:
        slots = min(left_in_leaf, LEAF_SIZE)
        for j in range(slots):
            d2 = 0.0
            for c in range(dim):
                delta = bxy[block, j, c] - query[c]
                d2 += delta * delta
            # The distance first: most points lose on it, and then their flags go unread.
            if found < k or d2 <= best_d2[row, k - 1]:
                if active[bid[block, j]]:
                    found = _offer(best_d2, best_i, row, found, k, d2, bid[block, j])
                    budget -= 1
                    if budget == 0:
                        break
            elif budget > 0:  # identical points: the rest are just as far
                budget = 0
                break
        left_in_leaf -= slots
        block = bid[block, NEXT]
    return found


@njit(cache=True, inline="always")
def _search(tree, active, query, k, stack_node, stack_box, lane, best_d2, best_i, row, leaf, top,
            slack, x, y, dim):
    """The search from the lane's stack of subtrees (and first the points of ``leaf``, unless it
    is -1) into row ``row`` of the k best: each subtree whose bound does not exceed the k-th best
    distance found so far is visited, nearer child first, the other child pushed."""
    coords, bxy, bid, nodes, split, state, axes = tree
    found = 0
    if leaf != -1:
        found = _scan_leaf(bxy, bid, active, query, k, nodes, leaf, 0, best_d2, best_i, row, dim)
    while top > 0:
        top -= 1
        node = stack_node[lane, top]
        if found == k and stack_box[lane, top] > best_d2[row, k - 1]:
            continue
        while nodes[node, LEFT] != -1:
            left = nodes[node, LEFT]
            right = left + 1
            d_left = _bound(split, left, query, x, y, slack, dim)
            d_right = _bound(split, right, query, x, y, slack, dim)
            if d_left <= d_right:
                near, far, d_near, d_far = left, right, d_left, d_right
            else:
                near, far, d_near, d_far = right, left, d_right, d_left
            if found < k or d_far <= best_d2[row, k - 1]:
                stack_node[lane, top] = far
                stack_box[lane, top] = d_far
                top += 1
            if found == k and d_near > best_d2[row, k - 1]:
                node = -1
                break
            node = near
        if node == -1:
            continue
        found = _scan_leaf(bxy, bid, active, query, k, nodes, node, found, best_d2, best_i, row, dim)
    return found


@njit(cache=True)
def within(tree, active, query, radius, stack_node, out):
    """Indices of active points within ``radius`` of ``query`` into ``out``; returns how many.

    Stops when ``out`` is full. Subtrees are skipped by their bound, as in ``knn``; the stack is
    lane 0 of ``stack_node`` (``new_stack()``).
    """
    coords, bxy, bid, nodes, split, state, axes = tree
    dim = len(axes)
    r2 = radius * radius
    slack = _slack(split, query, dim)
    x, y = _plane(query, dim)
    count = 0
    stack_node[0, 0] = 0
    top = 1
    while top > 0:
        top -= 1
        node = stack_node[0, top]
        if _bound(split, node, query, x, y, slack, dim) > r2:
            continue
        if nodes[node, LEFT] != -1:
            stack_node[0, top] = nodes[node, RIGHT]
            stack_node[0, top + 1] = nodes[node, LEFT]
            top += 2
            continue
        block = nodes[node, HEAD]
        left_in_leaf = nodes[node, COUNT]
        while block != -1:
            slots = min(left_in_leaf, LEAF_SIZE)
            for j in range(slots):
                p = bid[block, j]
                if active[p]:
                    d2 = 0.0
                    for c in range(dim):
                        delta = bxy[block, j, c] - query[c]
                        d2 += delta * delta
                    if d2 <= r2:
                        if count == out.shape[0]:
                            return count
                        out[count] = p
                        count += 1
            left_in_leaf -= slots
            block = bid[block, NEXT]
    return count
