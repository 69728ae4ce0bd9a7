"""Min-max multiple TSP: split N stops into K closed loops so that the longest loop is short.

A route is a list of stop indices into a symmetric (N, N) distance matrix, walked in order
and closed back to its first stop. The problem is NP-hard; for the tens of checkpoints of a
plant a local search gets close to optimal in milliseconds:

1. seeds: the best contiguous split of one good TSP tour, and k-medoids clusterings;
2. intra-route: 2-opt and Or-opt until no move shortens the loop;
3. inter-route: relocate a stop, or swap two, between two loops whenever the longer of the
   two gets shorter, until no such move is left;
4. iterated local search: ruin and recreate part of the best solution, re-run 2-3, keep it
   if better.

Every step is deterministic given the seed of the `numpy.random.Generator` passed in.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

Route = list[int]
Matrix = npt.NDArray[np.float64]
_EPS = 1e-9


def loop_length(route: Route, dist: Matrix) -> float:
    """Length of a closed loop: sum of d(r_i, r_{i+1}) including the way back to r_0."""
    if len(route) < 2:
        return 0.0
    r = np.asarray(route)
    return float(dist[r, _next(r)].sum())


def improve_route(route: Route, dist: Matrix) -> Route:
    """2-opt and Or-opt a closed loop to a local optimum (never lengthens it)."""
    route = list(route)
    improved = True
    while improved:
        improved = _two_opt(route, dist) | _or_opt(route, dist)
    return route


def _two_opt(route: Route, dist: Matrix) -> bool:
    # Reversing r[i+1..j] replaces edges (a,b), (c,e) by (a,c), (b,e).
    m, changed = len(route), False
    if m < 4:
        return False
    improved = True
    while improved:
        improved = False
        for i in range(m - 1):
            a, b = route[i], route[i + 1]
            for j in range(i + 2, m if i else m - 1):
                c, e = route[j], route[(j + 1) % m]
                if dist[a, c] + dist[b, e] < dist[a, b] + dist[c, e] - _EPS:
                    route[i + 1: j + 1] = route[i + 1: j + 1][::-1]
                    a, b = route[i], route[i + 1]
                    improved = changed = True
    return changed


def _or_opt(route: Route, dist: Matrix) -> bool:
    # Move a segment of 1..3 consecutive stops (maybe reversed) to the cheapest other edge.
    m, changed = len(route), False
    for seg_len in (1, 2, 3):
        if m < seg_len + 2:
            break
        i = 0
        while i < m:
            seg = [route[(i + k) % m] for k in range(seg_len)]
            prev, nxt = route[(i - 1) % m], route[(i + seg_len) % m]
            gain = dist[prev, seg[0]] + dist[seg[-1], nxt] - dist[prev, nxt]
            rest = [route[(i + seg_len + k) % m] for k in range(m - seg_len)]
            best, where, flip = gain - _EPS, None, False
            for p in range(len(rest) - 1):
                u, v = rest[p], rest[p + 1]
                fwd = dist[u, seg[0]] + dist[seg[-1], v] - dist[u, v]
                rev = dist[u, seg[-1]] + dist[seg[0], v] - dist[u, v]
                if fwd < best:
                    best, where, flip = fwd, p, False
                if rev < best:
                    best, where, flip = rev, p, True
            if where is None:
                i += 1
                continue
            moved = seg[::-1] if flip else seg
            route[:] = rest[: where + 1] + moved + rest[where + 1:]
            changed = True
            i = 0
    return changed


def nearest_neighbour_tour(dist: Matrix, stops: list[int], start: int) -> Route:
    """Greedy tour over `stops` from `start`: always walk to the closest unvisited stop."""
    left = [s for s in stops if s != start]
    tour = [start]
    while left:
        here = tour[-1]
        nxt = min(left, key=lambda s: (dist[here, s], s))
        tour.append(nxt)
        left.remove(nxt)
    return tour


def solve_tsp(dist: Matrix, rng: np.random.Generator, *, starts: int = 8) -> Route:
    """A good single tour through every stop: improved nearest-neighbour tours from a few starts."""
    n = len(dist)
    if n == 0:
        return []
    stops = list(range(n))
    first = rng.permutation(n)[: min(starts, n)]
    tours = [improve_route(nearest_neighbour_tour(dist, stops, int(s)), dist) for s in first]
    return min(tours, key=lambda t: loop_length(t, dist))


def split_tour(tour: Route, dist: Matrix, k: int) -> list[Route]:
    """Cut a cyclic tour into at most k contiguous loops, minimising the longest loop.

    Exact for the given tour: for every rotation, dynamic programming over cut points with
    f_m(j) = min_i max(f_{m-1}(i), c(i, j)), where c(i, j) is the closed-loop length of the
    stops q_i..q_{j-1}. Returns exactly k routes, padded with empty ones.
    """
    n = len(tour)
    if n == 0 or k <= 0:
        return [[] for _ in range(max(k, 0))]
    best_cost, best_routes = np.inf, [list(tour)]
    for s in range(n if k > 1 else 1):
        q = np.array(tour[s:] + tour[:s])
        step = dist[q[:-1], q[1:]]
        prefix = np.concatenate([[0.0], np.cumsum(step)])  # prefix[t] = path q_0..q_t
        i_idx, j_idx = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        last = np.clip(j_idx - 1, 0, n - 1)
        first = np.clip(i_idx, 0, n - 1)
        cost = prefix[last] - prefix[first] + dist[q[last], q[first]]
        cost[j_idx <= i_idx] = np.inf
        f = np.full(n + 1, np.inf)
        f[0] = 0.0
        choice = []
        for _ in range(min(k, n)):
            cand = np.maximum(f[:, None], cost)
            arg = np.argmin(cand, axis=0)
            f_new = cand[arg, np.arange(n + 1)]
            # Allowing fewer segments: keep the old value where it is no worse.
            keep = f <= f_new
            choice.append(np.where(keep, -1, arg))
            f = np.where(keep, f, f_new)
        if f[n] < best_cost - _EPS:
            best_cost = f[n]
            cuts, j = [], n
            for layer in reversed(choice):
                if j == 0:
                    break
                if layer[j] >= 0:
                    cuts.append((int(layer[j]), j))
                    j = int(layer[j])
            best_routes = [q[i:j].tolist() for i, j in reversed(cuts)]
    return best_routes + [[] for _ in range(k - len(best_routes))]


def cluster_routes(dist: Matrix, k: int, rng: np.random.Generator, *, iterations: int = 20) -> list[Route]:
    """K-medoids clusters of the stops, each toured: a seed that follows the plant's geography."""
    n = len(dist)
    if k >= n:
        return [[i] for i in range(n)] + [[] for _ in range(k - n)]
    # k-medoids++ seeding: later medoids far from the earlier ones.
    medoids = [int(rng.integers(n))]
    while len(medoids) < k:
        d = dist[:, medoids].min(axis=1) ** 2
        d[medoids] = 0.0
        medoids.append(int(rng.choice(n, p=d / d.sum())) if d.sum() > 0 else
                       next(i for i in range(n) if i not in medoids))
    for _ in range(iterations):
        label = np.argmin(dist[:, medoids], axis=1)
        label[medoids] = np.arange(k)
        new = []
        for c in range(k):
            members = np.flatnonzero(label == c)
            new.append(int(members[np.argmin(dist[np.ix_(members, members)].sum(axis=1))]))
        if new == medoids:
            break
        medoids = new
    label = np.argmin(dist[:, medoids], axis=1)
    label[medoids] = np.arange(k)
    routes = []
    for c in range(k):
        members = np.flatnonzero(label == c).tolist()
        routes.append(improve_route(nearest_neighbour_tour(dist, members, medoids[c]), dist))
    return routes


def balance(routes: list[Route], dist: Matrix, *, max_moves: int = 10_000) -> list[Route]:
    """Relocate and swap stops between loops while the longer loop of the pair gets shorter.

    A move between loops a and b is taken only if max(L_a', L_b') < max(L_a, L_b), so the
    longest loop never grows and the sorted lengths fall lexicographically: it terminates.
    """
    routes = [improve_route(r, dist) for r in routes]
    lengths = [loop_length(r, dist) for r in routes]
    for _ in range(max_moves):
        move = _find_move(routes, lengths, dist)
        if move is None:
            break
        a, b, ra, rb = move
        routes[a], routes[b] = improve_route(ra, dist), improve_route(rb, dist)
        lengths[a], lengths[b] = loop_length(routes[a], dist), loop_length(routes[b], dist)
    return routes


def _find_move(
    routes: list[Route], lengths: list[float], dist: Matrix
) -> tuple[int, int, Route, Route] | None:
    # Steepest descent for the longest loop that can be improved: among all relocations out
    # of it and swaps with a shorter loop, the move leaving the lower pair maximum.
    order = sorted(range(len(routes)), key=lambda r: (-lengths[r], r))
    for a in order:
        if len(routes[a]) < 2:
            break  # this loop and all after it have length 0
        best, move = lengths[a] - _EPS, None
        ra = np.asarray(routes[a])
        after_a = _lengths_after_removal(ra, lengths[a], dist)
        for b in order:
            if b == a or lengths[b] > lengths[a]:
                continue
            rb = np.asarray(routes[b], dtype=int)
            # Relocate ra[p] into b: L_a' = after_a[p], L_b' = L_b + cheapest insertion.
            reloc = np.maximum(after_a, lengths[b] + _insertion_costs(rb, ra, dist))
            p = int(np.argmin(reloc))
            if reloc[p] < best:
                best, move = reloc[p], ("relocate", b, p, -1)
            if len(rb):
                # Swap ra[p] and rb[q], each inserted where it costs least in the other loop.
                swap = np.maximum(_swap_lengths(ra, rb, lengths[a], dist),
                                  _swap_lengths(rb, ra, lengths[b], dist).T)
                q, p = np.unravel_index(int(np.argmin(swap)), swap.shape)
                if swap[q, p] < best:
                    best, move = swap[q, p], ("swap", b, int(p), int(q))
        if move is not None:
            kind, b, p, q = move
            x, rest_a = routes[a][p], routes[a][:p] + routes[a][p + 1:]
            if kind == "relocate":
                return a, b, rest_a, _insert_best(routes[b], x, dist)
            y, rest_b = routes[b][q], routes[b][:q] + routes[b][q + 1:]
            return a, b, _insert_best(rest_a, y, dist), _insert_best(rest_b, x, dist)
    return None


def _next(r: npt.NDArray[np.int_]) -> npt.NDArray[np.int_]:
    return np.concatenate((r[1:], r[:1]))


def _prev(r: npt.NDArray[np.int_]) -> npt.NDArray[np.int_]:
    return np.concatenate((r[-1:], r[:-1]))


def _lengths_after_removal(r: npt.NDArray[np.int_], length: float, dist: Matrix) -> Matrix:
    """(m,) loop length with stop r[p] removed: L - d(prev, x) - d(x, next) + d(prev, next)."""
    if len(r) <= 2:
        return np.zeros(len(r))
    prv, nxt = _prev(r), _next(r)
    return length - dist[prv, r] - dist[r, nxt] + dist[prv, nxt]


def _insertion_costs(r: npt.NDArray[np.int_], xs: npt.NDArray[np.int_], dist: Matrix) -> Matrix:
    """(len(xs),) cheapest increase of loop r's length from inserting each stop of xs."""
    if len(r) == 0:
        return np.zeros(len(xs))
    if len(r) == 1:
        return 2 * dist[xs, r[0]]
    nxt = _next(r)
    return (dist[xs][:, r] + dist[xs][:, nxt] - dist[r, nxt][None]).min(axis=1)


def _swap_lengths(r: npt.NDArray[np.int_], ys: npt.NDArray[np.int_], length: float, dist: Matrix) -> Matrix:
    """(len(ys), m) length of loop r with r[p] removed and ys[q] inserted where it costs least.

    Removing r[p] deletes edges p-1 and p and adds (prev, next); the cheapest remaining edge
    is among the three cheapest of the old loop, or the new one.
    """
    m = len(r)
    if m == 1:
        return np.zeros((len(ys), 1))
    if m == 2:
        # One stop u stays: the loop becomes u -> y -> u.
        return 2 * dist[ys][:, r[::-1]]
    prv, nxt = _prev(r), _next(r)
    edge = dist[ys][:, r] + dist[ys][:, nxt] - dist[r, nxt][None]  # (Y, m): insert on edge e
    cheapest = np.argsort(edge, axis=1, kind="stable")[:, :3]  # (Y, 3) edge indices, m >= 3
    values = np.take_along_axis(edge, cheapest, axis=1)
    # gone[y, p, j]: the j-th cheapest edge for y touches r[p] (it is edge p-1 or edge p).
    pos = np.arange(m)[None, :, None]
    gone = (cheapest[:, None, :] == pos) | (cheapest[:, None, :] == (pos - 1) % m)
    old_edge = np.where(gone, np.inf, values[:, None, :]).min(axis=2)  # (Y, m)
    new_edge = dist[ys][:, prv] + dist[ys][:, nxt] - dist[prv, nxt][None]
    return _lengths_after_removal(r, length, dist)[None] + np.minimum(old_edge, new_edge)


def _insert_best(route: Route, x: int, dist: Matrix) -> Route:
    """`route` with stop x inserted where it lengthens the loop least."""
    if len(route) < 2:
        return route + [x]
    r = np.asarray(route)
    nxt = _next(r)
    p = int(np.argmin(dist[r, x] + dist[x, nxt] - dist[r, nxt]))
    return route[: p + 1] + [x] + route[p + 1:]


def objective(routes: list[Route], dist: Matrix) -> tuple[float, float]:
    """(longest loop, total length): what the search minimises, in that order."""
    lengths = [loop_length(r, dist) for r in routes]
    return (max(lengths, default=0.0), sum(lengths))


def perturb(
    routes: list[Route], dist: Matrix, rng: np.random.Generator, *, fraction: float = 0.3
) -> list[Route]:
    """Ruin and recreate: pull a random `fraction` of the stops out, put each back where the
    loop it joins ends shortest, then balance again. Kicks the search out of a local optimum."""
    stops = [x for r in routes for x in r]
    count = min(len(stops), max(2, math.ceil(fraction * len(stops))))
    pulled = {int(x) for x in rng.choice(stops, size=count, replace=False)}
    routes = [[x for x in r if x not in pulled] for r in routes]
    for x in sorted(pulled, key=lambda _: rng.random()):
        grown = [_insert_best(r, x, dist) for r in routes]
        i = min(range(len(routes)), key=lambda j: (loop_length(grown[j], dist), j))
        routes[i] = grown[i]
    return balance(routes, dist)


def min_max_routes(
    dist: Matrix, k: int, *, seed: int = 0, restarts: int = 6, kicks: int = 40
) -> list[Route]:
    """K closed loops covering every stop once, with the longest loop as short as found.

    Args:
        dist: (N, N) symmetric distances, metres.
        k: number of loops (robots); loops are empty when k > N.
        seed: fixes every random choice.
        restarts: number of k-medoids seeds tried besides the tour split.
        kicks: iterated local search: perturbations of the best solution tried at the end.

    Returns:
        k routes of stop indices; never longer at its longest than `split_tour` of the
        tour that `solve_tsp` finds with the same seed.
    """
    if k <= 0:
        return []
    rng = np.random.default_rng(seed)
    seeds = [split_tour(solve_tsp(dist, rng), dist, k)]
    if 1 < k < len(dist):
        seeds += [cluster_routes(dist, k, rng) for _ in range(restarts)]
    best = min((balance(r, dist) for r in seeds), key=lambda r: objective(r, dist))
    if 1 < k < len(dist):
        for _ in range(kicks):
            candidate = perturb(best, dist, rng)
            if objective(candidate, dist) < objective(best, dist):
                best = candidate
    return best
