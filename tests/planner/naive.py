"""Slow, obvious pure-Python versions of the planner's kernels, to compare the fast ones against.

They draw the same random numbers in the same order as ``planner.pomcp._kernels`` (splitmix64),
so on small seeded cases the trees agree exactly. The POMCP uses dicts keyed by history
tuples (as the textbook does) instead of flat arrays; the model comes from
``planner.model.SearchProblem``, not from the kernels' packed parameters.
"""

from __future__ import annotations

import math

import numpy as np

from planner.model import SearchProblem

MASK64 = (1 << 64) - 1


class SplitMix64:
    """splitmix64 over Python ints."""

    def __init__(self, seed: int) -> None:
        self.state = seed & MASK64

    def next_u64(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        return z ^ (z >> 31)

    def uniform(self) -> float:
        return (self.next_u64() >> 11) * 2.0**-53

    def randint(self, n: int) -> int:
        return (self.next_u64() >> 33) % n


def sample_obs(problem: SearchProblem, robot: tuple[int, int], target: tuple[int, int], rng: SplitMix64) -> int:
    """The sensor, drawing like the kernel: inverse CDF over (none, true, perp1, perp2)."""
    cfg = problem.config
    dr, dc = target[0] - robot[0], target[1] - robot[1]
    m = abs(dr) + abs(dc)
    if m == 0:
        return 1
    if m > cfg.d_obs:
        return 0
    u = rng.uniform()
    if u < cfg.z_neg:
        return 0
    u -= cfg.z_neg
    vertical = abs(dr) > abs(dc) if abs(dr) != abs(dc) else rng.uniform() < 0.5
    true_o, p1, p2 = ((4 if dr > 0 else 5), 2, 3) if vertical else ((3 if dc > 0 else 2), 5, 4)
    if u < cfg.z_true:
        return true_o
    if u < cfg.z_true + cfg.z_prox:
        return p1
    return p2


def move(problem: SearchProblem, robot: tuple[int, int], a: int) -> tuple[int, int]:
    return problem.move(robot, a)


def toward(robot: tuple[int, int], goal: tuple[int, int], rng: SplitMix64) -> int:
    dr, dc = goal[0] - robot[0], goal[1] - robot[1]
    if abs(dr) + abs(dc) == 0:
        return 4
    if rng.randint(abs(dr) + abs(dc)) < abs(dr):
        return 1 if dr > 0 else 0
    return 3 if dc > 0 else 2


def credit(problem: SearchProblem, cell: tuple[int, int], credited: set, ball, probs=None, sensed=None) -> float:
    """Operator reward credited on entering ``cell``: each uncredited cell of the ball, weighted.

    With ``probs`` the weighted posterior mass newly sensed is added to ``sensed[0]``."""
    rows, cols = problem.shape
    total = 0.0
    for dr, dc, w in ball:
        r, c = cell[0] + dr, cell[1] + dc
        if 0 <= r < rows and 0 <= c < cols and (r, c) not in credited:
            credited.add((r, c))
            total += w * float(problem.op_reward[r, c])
            if probs is not None:
                sensed[0] += w * float(probs[r, c])
    return total


VISIT_BALL = ((0, 0, 1.0),)


def count_gaps(shape: tuple[int, int], credited: set) -> int:
    """Cells not credited whose N and S, or W and E, neighbours are credited or off the grid (full count)."""
    rows, cols = shape

    def covered(r: int, c: int) -> bool:
        return not (0 <= r < rows and 0 <= c < cols) or (r, c) in credited

    return sum(
        1
        for r in range(rows)
        for c in range(cols)
        if (r, c) not in credited
        and ((covered(r - 1, c) and covered(r + 1, c)) or (covered(r, c - 1) and covered(r, c + 1)))
    )


def rollout(problem, robot, battery, visited: set, target, steps, kind, rng, *,
            mdp_policy=None, cand_cells=(), cand_values=(), epsilon=0.0, ball=VISIT_BALL, tail=False,
            gap_penalty=0.0, root_gaps=0, gap_rollout=True, probs=None, remaining=0.0) -> float:
    """Discounted return of a rollout; ``visited`` (the set of credited cells) is mutated.

    With ``probs`` (expected rollouts) and the target not yet sensed, each step earns r_target x
    P(the newly sensed cells hold the target | not in the cells sensed so far) one step later,
    and the rest is weighted by P(not found yet); ``remaining`` is the unsensed mass."""
    cfg = problem.config
    tree_gaps = count_gaps(problem.shape, visited) - root_gaps if gap_penalty > 0 else 0
    total, disc, goal = 0.0, 1.0, None
    expect = probs is not None and kind == "greedy" and tuple(target) not in visited
    alive = 1.0
    cols = problem.shape[1]
    for _ in range(steps):
        if kind == "random":
            a = rng.randint(5)
        elif kind == "mdp":
            b = min(battery, mdp_policy.shape[0] - 1)
            a = int(mdp_policy[b, problem.flat(robot)]) if b >= 0 else 4
        else:
            if not expect and abs(target[0] - robot[0]) + abs(target[1] - robot[1]) <= cfg.d_obs:
                a = toward(robot, target, rng)
            elif rng.uniform() < epsilon:
                a = rng.randint(5)
            else:
                if goal is not None and divmod(int(cand_cells[goal]), cols) in visited:
                    goal = None
                if goal is None:
                    best = -1.0
                    for k, ci in enumerate(cand_cells):
                        cell = divmod(int(ci), cols)
                        if cell in visited:
                            continue
                        d = abs(cell[0] - robot[0]) + abs(cell[1] - robot[1])
                        score = cand_values[k] / (d + 1.0)
                        if score > best:
                            best, goal = score, k
                a = rng.randint(5) if goal is None else toward(robot, divmod(int(cand_cells[goal]), cols), rng)
        nxt = move(problem, robot, a)
        battery -= cfg.battery_cost
        rew = cfg.r_time
        if expect:
            got = [0.0]
            rew += credit(problem, nxt, visited, ball, probs, got)
            q = min(got[0] / remaining, 1.0) if remaining > 0 else 0.0
            total += disc * alive * (rew + cfg.discount * q * cfg.r_target)
            alive *= 1.0 - q
            remaining -= got[0]
            found = False
        else:
            found = nxt == target
            if found:
                rew += cfg.r_target
            rew += credit(problem, nxt, visited, ball)
            total += disc * rew
        disc *= cfg.discount
        robot = nxt
        if found or battery - int(problem.home_distance[robot]) <= cfg.home_margin:
            return total
    if tail and kind == "greedy":
        best = 0.0
        for k, ci in enumerate(cand_cells):
            cell = divmod(int(ci), cols)
            if cell in visited:
                continue
            d = abs(cell[0] - robot[0]) + abs(cell[1] - robot[1])
            if battery - cfg.battery_cost * d - int(problem.home_distance[cell]) <= cfg.home_margin:
                continue
            best = max(best, cand_values[k] * cfg.discount**d)
        total += disc * alive * best
    if gap_penalty > 0:
        made = count_gaps(problem.shape, visited) - root_gaps if gap_rollout else tree_gaps
        total -= disc * alive * gap_penalty * made
    return total


def naive_pomcp(problem: SearchProblem, robot, battery, visited_cells, probs: np.ndarray, *, n_sims: int,
                c: float, max_depth: int, seed: int, kind: str = "random", mdp_policy=None,
                cand_cells=(), cand_values=(), epsilon=0.0, ball=VISIT_BALL, tail=False,
                gap_penalty=0.0, gap_rollout=True, expected=False) -> dict:
    """Textbook POMCP with root sampling; returns N(h), N(h,a), Q(h,a) keyed by history tuples,
    and every root action's returns (``root_returns``)."""
    cfg = problem.config
    rng = SplitMix64(seed)
    cdf = np.cumsum(probs.ravel())
    cdf = cdf / cdf[-1]
    post = probs / probs.sum()
    open_mass = sum(float(post[r, c]) for r in range(post.shape[0]) for c in range(post.shape[1])
                    if (r, c) not in set(visited_cells))
    n_h: dict[tuple, int] = {(): 0}
    n_ha: dict[tuple, int] = {}
    q_ha: dict[tuple, float] = {}
    max_seen = 0
    root_returns: dict[int, list[float]] = {}
    root_gaps = count_gaps(problem.shape, set(visited_cells))
    for _ in range(n_sims):
        t = min(int(np.searchsorted(cdf, rng.uniform(), side="right")), cdf.size - 1)
        target = problem.cell(t)
        visited = set(visited_cells)
        r, b, h = tuple(robot), battery, ()
        path = []
        leaf = 0.0
        open_end = True
        sensed = [0.0]
        while len(path) < max_depth:
            untried = [a for a in range(5) if n_ha.get(h + (a,), 0) == 0]
            if untried:
                act = untried[rng.randint(len(untried))]
            else:
                logn = math.log(n_h[h])
                scores = [q_ha[h + (a,)] + c * math.sqrt(logn / n_ha[h + (a,)]) for a in range(5)]
                act = int(np.argmax(scores))
            nxt = move(problem, r, act)
            b -= cfg.battery_cost
            rew = cfg.r_time
            found = nxt == target
            if found:
                rew += cfg.r_target
            rew += credit(problem, nxt, visited, ball, post if expected else None, sensed)
            path.append((h, act, rew))
            r = nxt
            if found or b - int(problem.home_distance[r]) <= cfg.home_margin:
                open_end = False
                break
            o = sample_obs(problem, r, target, rng)
            child = h + (act, o)
            if child not in n_h:
                n_h[child] = 0
                if len(path) < max_depth:
                    leaf = rollout(problem, r, b, visited, target, max_depth - len(path), kind, rng,
                                   mdp_policy=mdp_policy, cand_cells=cand_cells, cand_values=cand_values,
                                   epsilon=epsilon, ball=ball, tail=tail,
                                   gap_penalty=gap_penalty, root_gaps=root_gaps, gap_rollout=gap_rollout,
                                   probs=post if expected else None, remaining=open_mass - sensed[0])
                    open_end = False
                break
            h = child
        if gap_penalty > 0 and open_end:
            leaf = -gap_penalty * (count_gaps(problem.shape, visited) - root_gaps)
        g = leaf
        for hh, act, rew in reversed(path):
            g = rew + cfg.discount * g
            if hh == ():
                root_returns.setdefault(act, []).append(g)
            n_h[hh] += 1
            k = hh + (act,)
            n_ha[k] = n_ha.get(k, 0) + 1
            q_ha[k] = q_ha.get(k, 0.0) + (g - q_ha.get(k, 0.0)) / n_ha[k]
        max_seen = max(max_seen, len(path))
    return {"n_h": n_h, "n_ha": n_ha, "q_ha": q_ha, "depth": max_seen, "root_returns": root_returns}


def naive_mdp_policy(problem: SearchProblem, target: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Value iteration over (battery, cell) by plain loops: (policy, values)."""
    cfg = problem.config
    rows, cols = problem.shape
    n = rows * cols
    values = np.zeros((cfg.battery_max + 1, n))
    policy = np.full((cfg.battery_max + 1, n), 4, dtype=np.int8)

    def terminal(cell, b):
        return cell == target or b - int(problem.home_distance[cell]) <= cfg.home_margin

    for b in range(cfg.battery_max + 1):
        for i in range(n):
            cell = problem.cell(i)
            if terminal(cell, b):
                continue
            qs = []
            for a in range(5):
                nxt = problem.move(cell, a)
                q = cfg.r_time
                if nxt == target:
                    q += cfg.r_target
                elif b - cfg.battery_cost >= 0 and not terminal(nxt, b - cfg.battery_cost):
                    q += cfg.discount * values[b - cfg.battery_cost, problem.flat(nxt)]
                qs.append(q)
            best = max(qs)
            values[b, i] = best
            policy[b, i] = next(a for a in range(5) if qs[a] > best - 1e-12)
    return policy, values


def naive_paired_returns(problem: SearchProblem, robot, battery, visited_cells, probs: np.ndarray, actions,
                         n_pairs: int, *, max_depth: int, seed: int, kind: str = "random", mdp_policy=None,
                         cand_cells=(), cand_values=(), epsilon=0.0, ball=VISIT_BALL, tail=False) -> np.ndarray:
    """Each action then a rollout, pair k of every action on the same target and random stream."""
    cfg = problem.config
    cdf = np.cumsum(probs.ravel())
    cdf = cdf / cdf[-1]
    base = SplitMix64(seed)
    out = np.zeros((len(actions), n_pairs))
    for k in range(n_pairs):
        pair_seed = base.next_u64()
        for j, act in enumerate(actions):
            rng = SplitMix64(pair_seed)
            target = problem.cell(min(int(np.searchsorted(cdf, rng.uniform(), side="right")), cdf.size - 1))
            visited = set(visited_cells)
            nxt = move(problem, tuple(robot), act)
            b = battery - cfg.battery_cost
            rew = cfg.r_time + credit(problem, nxt, visited, ball)
            if nxt == target:
                out[j, k] = rew + cfg.r_target
            elif b - int(problem.home_distance[nxt]) <= cfg.home_margin or max_depth <= 1:
                out[j, k] = rew
            else:
                out[j, k] = rew + cfg.discount * rollout(
                    problem, nxt, b, visited, target, max_depth - 1, kind, rng, mdp_policy=mdp_policy,
                    cand_cells=cand_cells, cand_values=cand_values, epsilon=epsilon, ball=ball, tail=tail)
    return out
