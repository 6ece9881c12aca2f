"""Searching an occupancy grid's cells (row i is y, column j is x, as in
:class:`~mssr_drake.messages.OccupancyGrid`): a mask grown by a disk, the cheapest
8-connected path (A*, compiled), and that path straightened where a segment is free. The
global planner (:mod:`~mssr_drake.systems.navigation.planner_math`) plans the robot's route
with them, and the simulated people (:mod:`~mssr_drake.systems.station.people_math`) their
walks.
"""

import heapq
import math

import numpy as np
from numba import njit

from mssr_drake.errors import MssrError


class PlanningError(MssrError, ValueError):
    """A start or goal the planner cannot use (outside the map, inside an obstacle)."""


def disk_offsets(radius_cells: float) -> np.ndarray:
    """(k, 2) integer (di, dj) offsets within ``radius_cells`` of the origin."""
    r = int(math.floor(radius_cells))
    di, dj = np.mgrid[-r:r + 1, -r:r + 1]
    keep = di * di + dj * dj <= radius_cells * radius_cells + 1e-9
    return np.stack([di[keep], dj[keep]], axis=-1)


def dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``mask`` grown by a disk of ``radius_cells`` (cells whose centre is within it)."""
    mask = np.ascontiguousarray(mask, bool)
    return _dilate(mask, disk_offsets(radius_cells))


@njit(cache=True)
def _dilate(mask, offsets):
    # The disk stamped round each marked cell: the cost grows with the obstacles, not with
    # the map (a building's walls are a few per cent of its cells).
    ny, nx = mask.shape
    out = mask.copy()
    for i in range(ny):
        for j in range(nx):
            if not mask[i, j]:
                continue
            for k in range(offsets.shape[0]):
                a, b = i + offsets[k, 0], j + offsets[k, 1]
                if 0 <= a < ny and 0 <= b < nx:
                    out[a, b] = True
    return out


#: :func:`squared_distances` where no cell is marked (a parabola that is never the nearest).
UNMARKED = 1e30


def squared_distances(mask: np.ndarray) -> np.ndarray:
    """(ny, nx) float: the squared distance [cells²] from each cell's centre to the nearest
    marked cell's centre (an integer; :data:`UNMARKED` or more where none is) — the
    exact Euclidean distance transform (Felzenszwalb and Huttenlocher's lower envelope,
    compiled). ``squared_distances(mask) <= r * r + 1e-9`` is ``dilate(mask, r)`` to the cell
    (but for a radius just short of a whole number, where :func:`disk_offsets` stops short:
    :func:`~mssr_drake.systems.navigation.planner_math.grown`), from one pass over the map."""
    return _squared_distances(np.ascontiguousarray(mask, bool))


@njit(cache=True)
def _squared_distances(mask):
    ny, nx = mask.shape
    big = UNMARKED
    # down and up each column (row by row: the array's order): the squared distance to the
    # nearest mark in the column
    f = np.empty((ny, nx))
    last = np.full(nx, -1, np.int64)
    for i in range(ny):
        for j in range(nx):
            if mask[i, j]:
                last[j] = i
            f[i, j] = big if last[j] < 0 else float((i - last[j]) * (i - last[j]))
    last[:] = -1
    for i in range(ny - 1, -1, -1):
        for j in range(nx):
            if mask[i, j]:
                last[j] = i
            if last[j] >= 0:
                d = float((last[j] - i) * (last[j] - i))
                if d < f[i, j]:
                    f[i, j] = d
    out = np.empty((ny, nx))
    v = np.empty(nx, np.int64)
    z = np.empty(nx + 1)
    for i in range(ny):             # along each row: the lower envelope of the parabolas
        k = 0
        v[0], z[0], z[1] = 0, -np.inf, np.inf
        for q in range(1, nx):
            while True:
                p = v[k]
                s = ((f[i, q] + q * q) - (f[i, p] + p * p)) / (2.0 * (q - p))
                if s > z[k]:
                    break
                k -= 1
            k += 1
            v[k], z[k], z[k + 1] = q, s, np.inf
        k = 0
        for q in range(nx):
            while z[k + 1] < q:
                k += 1
            out[i, q] = (q - v[k]) * (q - v[k]) + f[i, v[k]]
    return out


_MOVES = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)],
                  np.int64)


def cost_to_goal(blocked: np.ndarray, cost: np.ndarray, goal) -> np.ndarray:
    """Each cell's cost of the cheapest path from it to ``goal`` (row, column) by
    :func:`astar`'s moves and step costs (Dijkstra's search from the goal: a step costs the
    same both ways), inf where none reaches it. On a map that only gains blocked cells and
    cost from this one, the exact cost still to go is never less: :func:`astar`'s
    ``heuristic``, with which it visits little more than the cells of its path."""
    ny, nx = blocked.shape
    gi, gj = int(goal[0]), int(goal[1])
    if not (0 <= gi < ny and 0 <= gj < nx):
        raise PlanningError(f"the goal cell ({gi}, {gj}) is outside the map")
    out = np.full((ny, nx), np.inf)
    if not blocked[gi, gj]:
        # (the search from the goal to no cell, every cell's f its cost so far: Dijkstra's)
        _, flat = _astar(np.ascontiguousarray(blocked, bool), np.ascontiguousarray(cost, float),
                         gi, gj, -1, -1, _MOVES, np.zeros((ny + 2) * (nx + 2)))
        out[:] = flat.reshape(ny + 2, nx + 2)[1:-1, 1:-1]
    return out


def astar(blocked: np.ndarray, cost: np.ndarray, start, goal, *,
          check_reachable: bool = False, heuristic=None) -> list[tuple[int, int]] | None:
    """The cheapest 8-connected path of cells from ``start`` to ``goal`` (row, column), the
    step cost being its length times the mean of the two cells' costs; None if there is
    none. Diagonal steps may not cut a blocked corner. (Compiled: a building's map has
    10⁶–10⁷ cells, and a search may visit most of them.) ``check_reachable``: first whether
    the goal can be reached at all, by a breadth-first flood from both ends at once that
    stops as soon as either side's region is exhausted (a way a person blocks: the robot's
    side is the room it stands in; the search would visit all of it, and the rest of the
    building the goal's side holds, to find nothing) — for a caller that expects no path.
    ``heuristic``: :func:`cost_to_goal` for this goal on a map that this one only adds
    blocked cells and cost to (a building's static walls); else the octile distance. (A cell
    it cannot reach the goal from is not entered.)"""
    ny, nx = blocked.shape
    (si, sj), (gi, gj) = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    for name, (i, j) in (("start", (si, sj)), ("goal", (gi, gj))):
        if not (0 <= i < ny and 0 <= j < nx):
            raise PlanningError(f"the {name} cell ({i}, {j}) is outside the map")
    if blocked[si, sj] or blocked[gi, gj]:
        return None
    if check_reachable and not _reachable(np.ascontiguousarray(blocked, bool), si, sj, gi, gj,
                                          _MOVES):
        return None             # (the same answer, without the search of all the start reaches)
    h = np.empty(0) if heuristic is None else _flat_padded(
        np.ascontiguousarray(heuristic, float), np.inf)
    path, _ = _astar(np.ascontiguousarray(blocked, bool), np.ascontiguousarray(cost, float),
                     si, sj, gi, gj, _MOVES, h)
    return None if path.shape[0] == 0 else [(int(i), int(j)) for i, j in path]


@njit(cache=True)
def _flat_padded(a, border):
    # ``a`` (ny, nx) as flat indices k = i·W + j, W = nx + 2, with a one-cell ``border`` round
    # it (no move needs a bounds check)
    ny, nx = a.shape
    W = nx + 2
    out = np.full(W * (ny + 2), border)
    for i in range(ny):
        for j in range(nx):
            out[(i + 1) * W + j + 1] = a[i, j]
    return out


@njit(cache=True)
def _move_offsets(moves, W):
    # each move's step in flat indices, and its row part alone
    dk = np.empty(8, np.int64)
    dk_i = np.empty(8, np.int64)
    for m in range(8):
        dk_i[m] = moves[m, 0] * W
        dk[m] = dk_i[m] + moves[m, 1]
    return dk, dk_i


@njit(cache=True)
def _reachable(blocked, si, sj, gi, gj, moves):
    # Both ends flood the free cells one cell at a time in turn, with the search's moves (no
    # blocked corner cut: a move is allowed both ways or neither); they meet, or the side
    # that runs out first is a region the other end is not in.
    W = blocked.shape[1] + 2
    free = _flat_padded(~blocked, False)
    n = free.shape[0]
    side = np.zeros(n, np.int8)
    queues = np.empty((2, n), np.int64)
    heads, tails = np.zeros(2, np.int64), np.ones(2, np.int64)
    queues[0, 0], queues[1, 0] = (si + 1) * W + sj + 1, (gi + 1) * W + gj + 1
    if queues[0, 0] == queues[1, 0]:
        return True
    side[queues[0, 0]], side[queues[1, 0]] = 1, 2
    dk, dk_i = _move_offsets(moves, W)
    while True:
        for a in range(2):
            if heads[a] == tails[a]:
                return False
            k = queues[a, heads[a]]
            heads[a] += 1
            for m in range(8):
                t = k + dk[m]
                if not free[t]:
                    continue
                if moves[m, 0] != 0 and moves[m, 1] != 0 \
                        and not (free[k + moves[m, 1]] and free[k + dk_i[m]]):
                    continue          # (as the search: a blocked corner not cut)
                if side[t] == 0:
                    side[t] = a + 1
                    queues[a, tails[a]] = t
                    tails[a] += 1
                elif side[t] != a + 1:
                    return True


def regions(blocked: np.ndarray) -> np.ndarray:
    """(ny, nx) int64: each free cell's region, the cells :func:`astar` can reach one from
    the other (its moves: no blocked corner cut), numbered 0, 1, … in the order of their
    first cell (row by row); -1 on the blocked cells."""
    blocked = np.ascontiguousarray(blocked, bool)
    ny, nx = blocked.shape
    flat = _regions(blocked, _MOVES)
    return flat.reshape(ny + 2, nx + 2)[1:-1, 1:-1].copy()


@njit(cache=True)
def _regions(blocked, moves):
    # a breadth-first flood from each free cell no flood has reached yet
    W = blocked.shape[1] + 2
    free = _flat_padded(~blocked, False)
    n = free.shape[0]
    label = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    dk, dk_i = _move_offsets(moves, W)
    count = 0
    for first in range(n):
        if not free[first] or label[first] >= 0:
            continue
        label[first] = count
        head, tail = 0, 1
        queue[0] = first
        while head < tail:
            k = queue[head]
            head += 1
            for m in range(8):
                t = k + dk[m]
                if not free[t] or label[t] >= 0:
                    continue
                if moves[m, 0] != 0 and moves[m, 1] != 0 \
                        and not (free[k + moves[m, 1]] and free[k + dk_i[m]]):
                    continue          # (as the search: a blocked corner not cut)
                label[t] = count
                queue[tail] = t
                tail += 1
        count += 1
    return label


@njit(cache=True)
def _astar(blocked, cost, si, sj, gi, gj, moves, h):
    # Flat cell indices k = i·W + j over the map with a one-cell blocked border (no move
    # needs a bounds check); the heap's entries (f, g, k) break ties as (i, j) would. ``h``:
    # the heuristic over the same flat cells (empty: the octile distance). Returns the path
    # (empty: none) and every cell's cost from the start as far as the search went (the
    # goal (-1, -1): none, the search goes on until every cell the start reaches is done).
    W = blocked.shape[1] + 2
    free = _flat_padded(~blocked, False)
    cost_k = _flat_padded(cost, 0.0)
    n = free.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    dk, dk_i = _move_offsets(moves, W)
    step = np.empty(8)
    for m in range(8):
        step[m] = math.sqrt(2.0) if moves[m, 0] != 0 and moves[m, 1] != 0 else 1.0
    start_k, goal_k = (si + 1) * W + sj + 1, (gi + 1) * W + gj + 1
    c2 = math.sqrt(2.0) - 2
    given = h.shape[0] > 0
    di, dj = abs(start_k // W - gi - 1), abs(start_k % W - gj - 1)
    g[start_k] = 0.0
    heap = [(h[start_k] if given else (di + dj) + c2 * min(di, dj), 0.0, start_k)]
    while len(heap):
        _, gc, k = heapq.heappop(heap)
        if closed[k]:
            continue
        if k == goal_k:
            length = 1
            q = k
            while parent[q] >= 0:
                q = parent[q]
                length += 1
            out = np.empty((length, 2), np.int64)
            q = k
            for r in range(length - 1, -1, -1):
                out[r, 0], out[r, 1] = q // W - 1, q % W - 1
                q = parent[q]
            return out, g
        closed[k] = True
        ck = cost_k[k]
        for m in range(8):
            t = k + dk[m]
            # (a given bound that is admissible but not consistent may find a cell done
            # cheaper later: it is opened again — never with the octile distance)
            if not free[t] or (closed[t] and not given):
                continue
            if moves[m, 0] != 0 and moves[m, 1] != 0 \
                    and not (free[k + moves[m, 1]] and free[k + dk_i[m]]):
                continue
            ng = gc + step[m] * 0.5 * (ck + cost_k[t])
            if ng < g[t]:
                if given:
                    if h[t] == np.inf:
                        continue            # (no way on from there)
                    f = ng + h[t]
                    closed[t] = False
                else:
                    di, dj = abs(t // W - gi - 1), abs(t % W - gj - 1)
                    f = ng + ((di + dj) + c2 * min(di, dj))
                g[t] = ng
                parent[t] = k
                heapq.heappush(heap, (f, ng, t))
    return np.empty((0, 2), np.int64), g


def segment_free(blocked: np.ndarray, a, b) -> bool:
    """Whether the straight segment between cells ``a`` and ``b`` (row, column) crosses no
    blocked cell (sampled at a quarter cell)."""
    return _segment_free(blocked, float(a[0]), float(a[1]), float(b[0]), float(b[1]))


@njit(cache=True)
def _segment_free(blocked, a0, a1, b0, b1):
    n = max(2, int(math.ceil(4 * max(abs(b0 - a0), abs(b1 - a1)))) + 1)
    step = 1.0 / (n - 1)            # (numpy's linspace(0, 1, n): i · step, the last 1)
    for i in range(n):
        u = 1.0 if i == n - 1 else i * step
        if blocked[int(np.rint(a0 + u * (b0 - a0))), int(np.rint(a1 + u * (b1 - a1)))]:
            return False
    return True


def smooth_path(blocked: np.ndarray, path) -> list:
    """The grid path's corners: from each kept cell, the farthest later cell that a free
    straight segment reaches."""
    if len(path) <= 2:
        return list(path)
    out = [path[0]]
    k = 0
    while k < len(path) - 1:
        far = k + 1
        for m in range(len(path) - 1, k + 1, -1):
            if segment_free(blocked, path[k], path[m]):
                far = m
                break
        out.append(path[far])
        k = far
    return out
