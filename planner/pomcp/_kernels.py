"""Compiled kernels of the POMCP solver and the MDP rollout (numba, ``cache=True``). Private.

Only arrays and scalars cross this boundary; ``planner.pomcp.solver`` and ``planner.pomcp.mdp``
validate and shape the input (this module assumes validated input). Every random number comes
from a splitmix64 generator whose 64-bit state lives in a ``uint64[1]`` array that the caller
seeds, so a search is reproducible byte for byte and independent of numba's global RNG.

Problem parameters are packed in two vectors to keep one compiled signature:
``iparams`` (int64): [rows, cols, start_row, start_col, battery_cost, home_margin, d_obs]
``fparams`` (float64): [z_true, z_prox, z_neg, r_time, r_target, discount]
The credited set (cells whose operator reward was already collected: the visited cells, or with
``op_credit="sensed"`` every cell sensed so far) is a bit vector: cell ``i`` is bit ``i % 64`` of
word ``i // 64``. Entering a cell credits every uncredited cell of the "ball" (offsets
``ball_dr``, ``ball_dc`` with weights ``ball_w``; just (0, 0) with weight 1 for the POMDP's own
reward).

The step rule is one function: :func:`step_rule` (move, battery, time reward, target reward) and
:func:`home_terminal` (the home-margin terminal), called by :func:`rollout`, :func:`search`,
:func:`paired_returns` and :func:`mdp_value_iteration`; the operator reward is :func:`credit`'s
(:func:`credit_plain` in the tree). ``tests/planner/test_step_rule.py`` checks them against
``planner.model`` and that no kernel keeps a copy.

The search tree is flat arrays indexed by node id (node 0 is the root history), passed to
:func:`search` as one tuple ``tree = (h_visits, ha_visits, ha_value, ha_child, counters, root_m2,
log_visits)``:
``h_visits[h]``                 N(h): simulations that passed through history node h
``ha_visits[h * 5 + a]``        N(h, a): simulations that took action a at h
``ha_value[h * 5 + a]``         Q(h, a): running mean of the discounted return after (h, a)
``ha_child[(h * 5 + a) * 6 + o]`` id of the history node h a o, or -1 when not yet expanded
``counters``                    [nodes in use, simulations done, deepest tree depth reached]
``log_visits[n]``               log(n) for n < its length (:func:`log_table`, the same log as in the
                                loop): UCB1's log N(h) read instead of computed, a few per cent of a search

A greedy rollout picks its next goal (best value / (distance + 1) among the uncredited goal
cells) from a per-search goal table: for each cell the drone scans from, the ``GOAL_TOP`` best
goals in score order, built on the first ask (:func:`build_goals`); the first uncredited entry is
the answer, and only when all of them are credited is the full scan run. Every simulation of a
search starts from the same credited cells, so a cell's table holds for the whole search.

The helpers are plain ``@njit`` functions: LLVM inlines them where it pays. numba's own
``inline="always"`` (used up to 0.3.1) copied their IR into every caller and made a cold compile
of an evaluation's kernels take about 227 s a process; without it about 12 s (``bench``:
``kernel_cold_compile_s``), and they run as fast and give the same trees and episodes
(docs/planner.md, "Speed").

Every kernel is compiled with ``error_model="numpy"``: numba then emits no zero-division checks
(Python's ``ZeroDivisionError``) in its divisions and modulos. None of them can divide by zero
(``randint`` gets n >= 1, UCB1 divides by visited counts, the goal scan by distance + 1, the
sensed-mass share is guarded), so the trees are the same, and the simpler loops run 1-2% faster
on the default's searches, 10-25% on random rollouts (docs/planner.md, "Speed").
"""

from __future__ import annotations

import numpy as np
from numba import njit

# indices into iparams / fparams
I_ROWS, I_COLS, I_SR, I_SC, I_COST, I_MARGIN, I_DOBS = range(7)
F_ZTRUE, F_ZPROX, F_ZNEG, F_RTIME, F_RTARGET, F_DISCOUNT = range(6)
# indices into counters
C_NODES, C_SIMS, C_DEPTH = range(3)
# rollout kinds
ROLLOUT_RANDOM, ROLLOUT_MDP, ROLLOUT_GREEDY = 0, 1, 2

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S33 = np.uint64(33)
_INV53 = 1.0 / 9007199254740992.0  # 2**-53
_BELOW = 1.0 - 1e-9  # v < (best * _BELOW) * (d + 1) implies the rounded v / (d + 1) < best
GOAL_TOP = 16  # goals a search keeps per cell in its goal table (see goal_table)


@njit(cache=True, error_model="numpy")
def next_u64(rng: np.ndarray) -> np.uint64:
    """splitmix64: advance the state in rng[0] and return 64 random bits."""
    s = rng[0] + _GOLDEN
    rng[0] = s
    z = (s ^ (s >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(cache=True, error_model="numpy")
def uniform(rng: np.ndarray) -> float:
    """A float in [0, 1) with 53 random bits."""
    return float(next_u64(rng) >> _S11) * _INV53


@njit(cache=True, error_model="numpy")
def randint(rng: np.ndarray, n: int) -> int:
    """An int in [0, n) (31 random bits modulo n; bias below 1e-6 for n <= 2596*5)."""
    return int(next_u64(rng) >> _S33) % n


@njit(cache=True, error_model="numpy")
def is_set(bits: np.ndarray, i: int) -> bool:
    """Bit ``i`` of a packed uint64 bit set (the visited/credited cells)."""
    return bool((bits[i >> 6] >> np.uint64(i & 63)) & np.uint64(1))


@njit(cache=True, error_model="numpy")
def sample_obs(r: int, c: int, tr: int, tc: int, d_obs: int, z_true: float, z_prox: float,
               z_neg: float, rng: np.ndarray) -> int:
    """Draw the sensor's observation for robot (r, c) and target (tr, tc); see planner.model."""
    dr = tr - r
    dc = tc - c
    adr = dr if dr >= 0 else -dr
    adc = dc if dc >= 0 else -dc
    m = adr + adc
    if m == 0:
        return 1
    if m > d_obs:
        return 0
    u = uniform(rng)
    if u < z_neg:
        return 0
    u -= z_neg
    if adr > adc:
        vertical = True
    elif adc > adr:
        vertical = False
    else:
        vertical = uniform(rng) < 0.5
    if vertical:
        true_o = 4 if dr > 0 else 5
        p1 = 2
        p2 = 3
    else:
        true_o = 3 if dc > 0 else 2
        p1 = 5
        p2 = 4
    if u < z_true:
        return true_o
    if u < z_true + z_prox:
        return p1
    return p2


@njit(cache=True, error_model="numpy")
def move(r: int, c: int, a: int, rows: int, cols: int) -> tuple[int, int]:
    """Cell reached by action a (0 N, 1 S, 2 W, 3 E, 4 stay), clamped to the grid."""
    if a == 0:
        return (r - 1 if r > 0 else r), c
    if a == 1:
        return (r + 1 if r < rows - 1 else r), c
    if a == 2:
        return r, (c - 1 if c > 0 else c)
    if a == 3:
        return r, (c + 1 if c < cols - 1 else c)
    return r, c


@njit(cache=True, error_model="numpy")
def step_rule(r: int, c: int, a: int, b: int, tr: int, tc: int, rows: int, cols: int, cost: int, r_time: float,
              r_target: float, can_find: bool) -> tuple[int, int, int, float, bool]:
    """The POMDP's step (planner.model) as every kernel plays it: move, battery, time and target reward.

    Returns (row, col, battery, reward, found); ``found`` needs ``can_find`` (an expected rollout
    earns the target's reward as the mass it senses instead) and entering (tr, tc). The operator
    reward is :func:`credit`'s and the terminal :func:`home_terminal`'s, added by the caller.
    """
    nr, nc = move(r, c, a, rows, cols)
    rew = r_time
    found = can_find and nr == tr and nc == tc
    if found:
        rew += r_target
    return nr, nc, b - cost, rew, found


@njit(cache=True, error_model="numpy")
def home_terminal(r: int, c: int, b: int, sr: int, sc: int, margin: int) -> bool:
    """The battery terminal: battery - manhattan((r, c), start) <= home_margin (just enough to fly home)."""
    hr = r - sr if r >= sr else sr - r
    hc = c - sc if c >= sc else sc - c
    return b - (hr + hc) <= margin


@njit(cache=True, error_model="numpy")
def toward(r: int, c: int, gr: int, gc: int, rng: np.ndarray) -> int:
    """A move that shortens the Manhattan distance to (gr, gc); axis drawn by remaining length."""
    dr = gr - r
    dc = gc - c
    adr = dr if dr >= 0 else -dr
    adc = dc if dc >= 0 else -dc
    if adr + adc == 0:
        return 4
    if randint(rng, adr + adc) < adr:
        return 1 if dr > 0 else 0
    return 3 if dc > 0 else 2


@njit(cache=True, error_model="numpy")
def covered(bits: np.ndarray, r: int, c: int, rows: int, cols: int) -> bool:
    """Credited, or outside the grid (the border needs no pass of its own beyond it)."""
    if r < 0 or r >= rows or c < 0 or c >= cols:
        return True
    return is_set(bits, r * cols + c)


@njit(cache=True, error_model="numpy")
def is_gap(bits: np.ndarray, r: int, c: int, rows: int, cols: int) -> bool:
    """An uncredited cell of the grid whose two opposite neighbours (N and S, or W and E) are covered.

    Such a cell lies between two sensed swaths: sensing it now costs a step aside, later a flight back.
    """
    if r < 0 or r >= rows or c < 0 or c >= cols or is_set(bits, r * cols + c):
        return False
    if covered(bits, r - 1, c, rows, cols) and covered(bits, r + 1, c, rows, cols):
        return True
    return covered(bits, r, c - 1, rows, cols) and covered(bits, r, c + 1, rows, cols)


@njit(cache=True, error_model="numpy")
def gaps_around(bits: np.ndarray, r: int, c: int, rows: int, cols: int) -> int:
    """Gap cells among (r, c) and its four neighbours: the only cells whose status crediting (r, c) changes."""
    n = 0
    if is_gap(bits, r, c, rows, cols):
        n += 1
    if is_gap(bits, r - 1, c, rows, cols):
        n += 1
    if is_gap(bits, r + 1, c, rows, cols):
        n += 1
    if is_gap(bits, r, c - 1, rows, cols):
        n += 1
    if is_gap(bits, r, c + 1, rows, cols):
        n += 1
    return n


@njit(cache=True, error_model="numpy")
def credit(nr: int, nc: int, rows: int, cols: int, cbuf: np.ndarray, op: np.ndarray,
           ball_dr: np.ndarray, ball_dc: np.ndarray, ball_w: np.ndarray, gaps: np.ndarray,
           track: bool, probs: np.ndarray, mass: np.ndarray, track_mass: bool) -> float:
    """Operator reward newly credited on entering (nr, nc): every not-yet-credited cell of the ball.

    With ``track`` it also adds to ``gaps[0]`` the change in the number of gap cells it makes;
    with ``track_mass`` it adds to ``mass[0]`` the posterior mass it newly senses (weighted).
    """
    total = 0.0
    for k in range(ball_dr.shape[0]):
        r = nr + ball_dr[k]
        c = nc + ball_dc[k]
        if r < 0 or r >= rows or c < 0 or c >= cols:
            continue
        idx = r * cols + c
        w = idx >> 6
        bit = np.uint64(1) << np.uint64(idx & 63)
        if not (cbuf[w] & bit):
            if track:
                before = gaps_around(cbuf, r, c, rows, cols)
                cbuf[w] |= bit
                gaps[0] += gaps_around(cbuf, r, c, rows, cols) - before
            else:
                cbuf[w] |= bit
            total += ball_w[k] * op[idx]
            if track_mass:
                mass[0] += ball_w[k] * probs[idx]
    return total


@njit(cache=True, error_model="numpy")
def credit_plain(nr: int, nc: int, rows: int, cols: int, cbuf: np.ndarray, op: np.ndarray,
                 ball_dr: np.ndarray, ball_dc: np.ndarray, ball_w: np.ndarray) -> float:
    """:func:`credit` counting nothing: the tree's loop in :func:`search` uses it.

    With the counting inlined there the whole search ran at half speed (1.0 against 0.55 million
    simulations a second, random rollouts, measured when the helpers were inlined by numba),
    whether or not anything was counted; calling :func:`credit` with constant ``False`` flags, or
    its counting out of line, was as slow, hence this second, plain copy of the loop.
    """
    total = 0.0
    for k in range(ball_dr.shape[0]):
        r = nr + ball_dr[k]
        c = nc + ball_dc[k]
        if r < 0 or r >= rows or c < 0 or c >= cols:
            continue
        idx = r * cols + c
        w = idx >> 6
        bit = np.uint64(1) << np.uint64(idx & 63)
        if not (cbuf[w] & bit):
            cbuf[w] |= bit
            total += ball_w[k] * op[idx]
    return total


@njit(cache=True, error_model="numpy")
def count_path(root_bits: np.ndarray, sbuf: np.ndarray, path_cell: np.ndarray, npath: int, rows: int, cols: int,
               op: np.ndarray, ball_dr: np.ndarray, ball_dc: np.ndarray, ball_w: np.ndarray, gaps: np.ndarray,
               track: bool, probs: np.ndarray, mass: np.ndarray, track_mass: bool) -> None:
    """The gap cells made (``gaps[0]``) and posterior mass sensed (``mass[0]``) by the tree's first
    ``npath`` moves, by crediting them again from the root in the scratch bits ``sbuf``."""
    sbuf[:] = root_bits
    gaps[0] = 0
    mass[0] = 0.0
    for i in range(npath):
        cell = path_cell[i]
        credit(cell // cols, cell % cols, rows, cols, sbuf, op, ball_dr, ball_dc, ball_w, gaps, track, probs, mass,
               track_mass)


@njit(cache=True, error_model="numpy")
def goal_table(n_cells: int, greedy: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A search's empty goal table: ``(top, count, scores)``, ``count[cell] = -1`` until built.

    ``top[cell * GOAL_TOP + j]`` is the j-th best goal from ``cell`` (see :func:`build_goals`);
    ``scores`` is the builder's scratch. Empty (one cell) when the rollouts are not greedy.
    64 bytes a cell, of which only the cells asked from are written (a 1000 x 1000 grid: a default
    search in about 12 ms on this machine).
    """
    n = n_cells if greedy else 1
    return (np.empty(n * GOAL_TOP, dtype=np.int32), np.full(n, -1, dtype=np.int32),
            np.empty(GOAL_TOP, dtype=np.float64))


@njit(cache=True, error_model="numpy")
def build_goals(cell: int, r: int, c: int, cand_cells: np.ndarray, cand_values: np.ndarray, cand_r: np.ndarray,
                cand_c: np.ndarray, root_bits: np.ndarray, radius: int, bound_div: float, top: np.ndarray,
                scores: np.ndarray) -> int:
    """The ``GOAL_TOP`` best goals from (r, c), best score first, ties by lower index; returns how many.

    Score = value / (distance + 1), as the rollout's scan. Left out: goals credited at the root
    (credited in every simulation) and goals within the ball's radius of (r, c) (credited whenever
    the drone is at (r, c)). Fewer than ``GOAL_TOP`` entries means every other goal was left out.
    """
    base = cell * GOAL_TOP
    n = 0
    for k in range(cand_cells.shape[0]):
        v = cand_values[k]
        if n == GOAL_TOP and v < (bound_div * scores[GOAL_TOP - 1]) * _BELOW:
            break  # sorted by value, and distance + 1 >= bound_div: no later goal scores as high
        dr = cand_r[k] - r
        dc = cand_c[k] - c
        d = (dr if dr >= 0 else -dr) + (dc if dc >= 0 else -dc)
        if d <= radius or is_set(root_bits, cand_cells[k]):
            continue
        if n == GOAL_TOP and v < scores[GOAL_TOP - 1] * (d + 1.0) * _BELOW:
            continue  # its rounded score is at most the last one's: it cannot enter (no division needed)
        score = v / (d + 1.0)
        if n < GOAL_TOP:
            pos = n
            n += 1
        elif score > scores[GOAL_TOP - 1]:
            pos = GOAL_TOP - 1  # the last entry drops out
        else:
            continue
        while pos > 0 and scores[pos - 1] < score:  # after equal scores: ties keep the lower index first
            scores[pos] = scores[pos - 1]
            top[base + pos] = top[base + pos - 1]
            pos -= 1
        scores[pos] = score
        top[base + pos] = k
    return n


@njit(cache=True, error_model="numpy")
def scan_goals(r: int, c: int, vbuf: np.ndarray, cand_cells: np.ndarray, cand_values: np.ndarray,
               cand_r: np.ndarray, cand_c: np.ndarray, bound_div: float) -> int:
    """The uncredited goal of best value / (distance + 1) from (r, c), -1 if none: the full scan."""
    goal = -1
    best = -1.0
    stop = -bound_div  # bound_div * best, updated with best
    skip = -_BELOW  # best * _BELOW, updated with best
    for k in range(cand_cells.shape[0]):
        v = cand_values[k]
        if v <= stop:
            break  # sorted by value: no later candidate can score higher
        dr = cand_r[k] - r
        dc = cand_c[k] - c
        d = (dr if dr >= 0 else -dr) + (dc if dc >= 0 else -dc)
        if v < skip * (d + 1.0):
            continue  # v / (d + 1) < best even after rounding: no division needed
        if is_set(vbuf, cand_cells[k]):
            continue
        score = v / (d + 1.0)
        if score > best:
            best = score
            goal = k
            stop = bound_div * best
            skip = best * _BELOW
    return goal


@njit(cache=True, error_model="numpy")
def next_goal(r: int, c: int, cols: int, vbuf: np.ndarray, root_bits: np.ndarray, cand_cells: np.ndarray,
              cand_values: np.ndarray, cand_r: np.ndarray, cand_c: np.ndarray, radius: int, bound_div: float,
              goals: tuple) -> int:
    """The rollout's next goal from (r, c): the first uncredited entry of the cell's goal table.

    The table is built on the first ask from a cell in a search; only when all its ``GOAL_TOP``
    entries are credited does the full scan run. Same answer as the scan (the textbook argmax).
    """
    top, count, scores = goals
    cell = r * cols + c
    n = count[cell]
    if n < 0:
        n = build_goals(cell, r, c, cand_cells, cand_values, cand_r, cand_c, root_bits, radius, bound_div, top,
                        scores)
        count[cell] = n
    base = cell * GOAL_TOP
    for j in range(n):
        k = top[base + j]
        if not is_set(vbuf, cand_cells[k]):
            return k
    if n < GOAL_TOP:
        return -1  # the table holds every goal that can be uncredited here
    return scan_goals(r, c, vbuf, cand_cells, cand_values, cand_r, cand_c, bound_div)


@njit(cache=True, error_model="numpy")
def rollout(r: int, c: int, b: int, vbuf: np.ndarray, tr: int, tc: int, steps: int,
            iparams: np.ndarray, fparams: np.ndarray, op: np.ndarray, ball_dr: np.ndarray,
            ball_dc: np.ndarray, ball_w: np.ndarray, kind: int,
            mdp_policy: np.ndarray, cand_cells: np.ndarray, cand_values: np.ndarray,
            cand_r: np.ndarray, cand_c: np.ndarray, epsilon: float, tail: bool, gap_penalty: float, gaps: np.ndarray, gap_rollout: bool,
            probs: np.ndarray, mass: np.ndarray, open_mass: float, expected: bool,
            rng: np.ndarray, root_bits: np.ndarray, goals: tuple) -> float:
    """Discounted return of ``steps`` rollout steps from (r, c, b) with credited bits vbuf (mutated).

    With ``gap_penalty > 0`` the gap cells made since the root (``gaps[0]``: the tree's, and the
    rollout's too when ``gap_rollout``) cost ``gap_penalty`` each, discounted, when the depth runs
    out: the return flight they will need.

    With ``expected`` (greedy rollouts) and the sampled target not yet sensed in this simulation,
    the rollout does not play the sampled target: each step earns ``r_target`` times the
    probability that the cells it newly senses hold the target (their posterior mass over the mass
    not yet sensed, ``open_mass - mass[0]``), one step later, and later rewards are weighted by the
    probability that it was not found: the expectation over targets instead of one draw.

    ``cand_r``, ``cand_c`` are the goal cells' rows and columns. Choosing the next goal was most of
    a greedy rollout's time; it now reads the search's goal table (``goals``, :func:`next_goal`:
    the best goals from each cell, built once a search, about 30% faster episodes) and scans all
    goals only when the table's are all credited; ``root_bits`` are the root's credited cells.
    """
    rows = iparams[I_ROWS]
    cols = iparams[I_COLS]
    sr = iparams[I_SR]
    sc = iparams[I_SC]
    cost = iparams[I_COST]
    margin = iparams[I_MARGIN]
    d_obs = iparams[I_DOBS]
    r_time = fparams[F_RTIME]
    r_target = fparams[F_RTARGET]
    gamma = fparams[F_DISCOUNT]
    total = 0.0
    disc = 1.0
    goal = -1
    n_cand = cand_cells.shape[0]
    # an uncredited cell is farther than the ball's radius (entering a cell credits its ball),
    # so score = value / (d + 1) <= value / bound_div
    radius = 0
    for k in range(ball_dr.shape[0]):
        m = abs(ball_dr[k]) + abs(ball_dc[k])
        if m > radius:
            radius = m
    bound_div = radius + 2.0
    b_rows = mdp_policy.shape[0]
    track = gap_penalty > 0.0 and gap_rollout
    ti = tr * cols + tc
    exp_mode = expected and kind == ROLLOUT_GREEDY and not is_set(vbuf, ti)
    alive = 1.0
    rem = open_mass - mass[0]
    for _ in range(steps):
        if kind == ROLLOUT_RANDOM:
            a = randint(rng, 5)
        elif kind == ROLLOUT_MDP:
            bi = b if b < b_rows else b_rows - 1
            a = int(mdp_policy[bi, r * cols + c]) if bi >= 0 else 4
        else:
            dtr = tr - r if tr >= r else r - tr
            dtc = tc - c if tc >= c else c - tc
            if dtr + dtc <= d_obs and not exp_mode:
                a = toward(r, c, tr, tc, rng)  # the sensor points at the target: follow it
            elif uniform(rng) < epsilon:
                a = randint(rng, 5)
            else:
                if goal >= 0:
                    gi = cand_cells[goal]
                    if is_set(vbuf, gi):
                        goal = -1
                if goal < 0:
                    goal = next_goal(r, c, cols, vbuf, root_bits, cand_cells, cand_values, cand_r, cand_c, radius,
                                     bound_div, goals)
                if goal < 0:
                    a = randint(rng, 5)
                else:
                    a = toward(r, c, cand_r[goal], cand_c[goal], rng)
        nr, nc, b, rew, found = step_rule(r, c, a, b, tr, tc, rows, cols, cost, r_time, r_target, not exp_mode)
        before = mass[0]
        if track or exp_mode:
            rew += credit(nr, nc, rows, cols, vbuf, op, ball_dr, ball_dc, ball_w, gaps, track, probs, mass, exp_mode)
        else:
            rew += credit_plain(nr, nc, rows, cols, vbuf, op, ball_dr, ball_dc, ball_w)
        if exp_mode:
            q = (mass[0] - before) / rem if rem > 0.0 else 0.0
            if q > 1.0:
                q = 1.0
            total += disc * alive * (rew + gamma * q * r_target)  # sensed now, found one step later
            alive *= 1.0 - q
            rem -= mass[0] - before
        else:
            total += disc * rew
        disc *= gamma
        r = nr
        c = nc
        if found or home_terminal(r, c, b, sr, sc, margin):
            return total
    if tail and kind == ROLLOUT_GREEDY:
        # the depth ran out before a terminal: add the discounted value of the best goal that
        # can still be reached and flown home from (gamma ** distance * value)
        best = 0.0
        for k in range(n_cand):
            if cand_values[k] * gamma <= best:
                break  # sorted by value, and d >= 1
            if is_set(vbuf, cand_cells[k]):
                continue
            gr = cand_r[k]
            gc = cand_c[k]
            d = (gr - r if gr >= r else r - gr) + (gc - c if gc >= c else c - gc)
            if home_terminal(gr, gc, b - cost * d, sr, sc, margin):
                continue  # the goal is reached too late to fly home from
            v = cand_values[k] * gamma ** d
            if v > best:
                best = v
        total += disc * alive * best
    if gap_penalty > 0.0:
        total -= disc * alive * gap_penalty * gaps[0]
    return total


@njit(cache=True, error_model="numpy")
def search(n_sims: int, root: tuple, model: tuple, settings: tuple, tree: tuple, rng: np.ndarray) -> None:
    """Run ``n_sims`` POMCP simulations from the root, growing ``tree`` in place.

    ``root`` = (robot row, robot col, battery, credited bits, target cdf over flat cells);
    ``model`` = (iparams, fparams, op reward (flat), ball_dr, ball_dc, ball_w);
    ``settings`` = (ucb c, max depth, rollout kind, mdp policy, greedy goal cells, their values,
    greedy epsilon, greedy tail, gap penalty, gap rollout, posterior (flat), its mass on
    uncredited cells, expected rollouts); ``tree`` = (h_visits, ha_visits, ha_value,
    ha_child, counters, root_m2, log_visits), ``root_m2[a]`` the sum of squared deviations of the root action
    a's returns from their mean (Welford), so the solver can report how noisy each value is. A simulation that reaches the depth without a terminal ends with the
    leaf value ``-gap_penalty x`` (gap cells made since the root), discounted like the rest.
    """
    root_r, root_c, root_b, root_bits, target_cdf = root
    iparams, fparams, op, ball_dr, ball_dc, ball_w = model
    (ucb_c, max_depth, kind, mdp_policy, cand_cells, cand_values, epsilon, tail, gap_penalty, gap_rollout,
     probs, open_mass, expected) = settings
    h_visits, ha_visits, ha_value, ha_child, counters, root_m2, log_visits = tree
    n_logs = log_visits.shape[0]
    rows = iparams[I_ROWS]
    cols = iparams[I_COLS]
    sr = iparams[I_SR]
    sc = iparams[I_SC]
    cost = iparams[I_COST]
    margin = iparams[I_MARGIN]
    d_obs = iparams[I_DOBS]
    z_true = fparams[F_ZTRUE]
    z_prox = fparams[F_ZPROX]
    z_neg = fparams[F_ZNEG]
    r_time = fparams[F_RTIME]
    r_target = fparams[F_RTARGET]
    gamma = fparams[F_DISCOUNT]
    capacity = h_visits.shape[0]
    n_cells = target_cdf.shape[0]
    vbuf = np.empty_like(root_bits)
    path_h = np.empty(max_depth, dtype=np.int64)
    path_a = np.empty(max_depth, dtype=np.int64)
    path_r = np.empty(max_depth, dtype=np.float64)
    path_cell = np.empty(max_depth, dtype=np.int64)
    sbuf = np.empty_like(root_bits)
    gaps = np.zeros(1, dtype=np.int64)
    track = gap_penalty > 0.0
    mass = np.zeros(1, dtype=np.float64)  # posterior mass sensed in this simulation (expected rollouts)
    counting = track or expected
    cand_r = cand_cells // cols
    cand_c = cand_cells - cand_r * cols
    goals = goal_table(n_cells, kind == ROLLOUT_GREEDY)
    for _ in range(n_sims):
        # root sampling: a target from the belief
        t = np.searchsorted(target_cdf, uniform(rng), side="right")
        if t >= n_cells:
            t = n_cells - 1
        tr = t // cols
        tc = t - tr * cols
        vbuf[:] = root_bits
        r = root_r
        c = root_c
        b = root_b
        h = 0
        npath = 0
        leaf = 0.0
        gaps[0] = 0
        mass[0] = 0.0
        open_end = True  # reached the depth in the tree without a terminal or a rollout
        while npath < max_depth:
            # UCB1 action selection; untried actions first, uniformly at random
            base = h * 5
            n_untried = 0
            for a in range(5):
                if ha_visits[base + a] == 0:
                    n_untried += 1
            if n_untried > 0:
                pick = randint(rng, n_untried)
                act = 0
                for a in range(5):
                    if ha_visits[base + a] == 0:
                        if pick == 0:
                            act = a
                            break
                        pick -= 1
            else:
                nh = h_visits[h]
                logn = log_visits[nh] if nh < n_logs else np.log(nh)
                best = -np.inf
                act = 0
                for a in range(5):
                    k = base + a
                    score = ha_value[k] + ucb_c * np.sqrt(logn / ha_visits[k])
                    if score > best:
                        best = score
                        act = a
            nr, nc, b, rew, found = step_rule(r, c, act, b, tr, tc, rows, cols, cost, r_time, r_target, True)
            rew += credit_plain(nr, nc, rows, cols, vbuf, op, ball_dr, ball_dc, ball_w)
            path_cell[npath] = nr * cols + nc
            path_h[npath] = h
            path_a[npath] = act
            path_r[npath] = rew
            npath += 1
            r = nr
            c = nc
            if found or home_terminal(r, c, b, sr, sc, margin):
                open_end = False
                break
            o = sample_obs(r, c, tr, tc, d_obs, z_true, z_prox, z_neg, rng)
            slot = (base + act) * 6 + o
            child = ha_child[slot]
            if child < 0:
                if counters[C_NODES] < capacity:
                    child = counters[C_NODES]
                    counters[C_NODES] += 1
                    ha_child[slot] = child
                if npath < max_depth:
                    if counting:
                        count_path(root_bits, sbuf, path_cell, npath, rows, cols, op, ball_dr, ball_dc, ball_w,
                                   gaps, track, probs, mass, expected)
                    leaf = rollout(r, c, b, vbuf, tr, tc, max_depth - npath, iparams, fparams, op,
                                   ball_dr, ball_dc, ball_w, kind, mdp_policy, cand_cells,
                                   cand_values, cand_r, cand_c, epsilon, tail, gap_penalty, gaps, gap_rollout, probs, mass,
                                   open_mass, expected, rng, root_bits, goals)
                    open_end = False
                break
            h = child
        if track and open_end:
            count_path(root_bits, sbuf, path_cell, npath, rows, cols, op, ball_dr, ball_dc, ball_w,
                       gaps, track, probs, mass, expected)
            leaf = -gap_penalty * gaps[0]
        g = leaf
        for i in range(npath - 1, -1, -1):
            g = path_r[i] + gamma * g
            hh = path_h[i]
            k = hh * 5 + path_a[i]
            h_visits[hh] += 1
            ha_visits[k] += 1
            before = ha_value[k]
            ha_value[k] += (g - before) / ha_visits[k]
            if i == 0:  # the root (node 0 is only ever at the head of a path)
                root_m2[path_a[0]] += (g - before) * (g - ha_value[k])
        counters[C_SIMS] += 1
        if npath > counters[C_DEPTH]:
            counters[C_DEPTH] = npath


@njit(cache=True, error_model="numpy")
def log_table(n: int) -> np.ndarray:
    """log(i) for i in 0..n-1 (-inf at 0), computed as :func:`search` computes log N(h)."""
    out = np.empty(n, dtype=np.float64)
    for i in range(n):
        out[i] = np.log(np.int64(i))
    return out


@njit(cache=True, error_model="numpy")
def paired_returns(actions: np.ndarray, n_pairs: int, root: tuple, model: tuple, settings: tuple,
                   seed: int) -> np.ndarray:
    """(len(actions), n_pairs) returns of "take the action, then roll out", with common random numbers.

    Pair k draws one target from the root belief and one random stream (splitmix64 seeded from
    ``seed`` and k) and plays every action against that same target and stream, so the pairwise
    differences of two rows are free of the target draw's noise (the rollout's reward of up to
    r_target dominates the spread of a single return). ``root``, ``model`` and ``settings`` are
    those of :func:`search`; the rollout is the search's (depth ``max_depth - 1`` after the action).
    """
    root_r, root_c, root_b, root_bits, target_cdf = root
    iparams, fparams, op, ball_dr, ball_dc, ball_w = model
    (_c, max_depth, kind, mdp_policy, cand_cells, cand_values, epsilon, tail, gap_penalty, gap_rollout,
     probs, open_mass, expected) = settings
    rows = iparams[I_ROWS]
    cols = iparams[I_COLS]
    sr = iparams[I_SR]
    sc = iparams[I_SC]
    cost = iparams[I_COST]
    margin = iparams[I_MARGIN]
    r_time = fparams[F_RTIME]
    r_target = fparams[F_RTARGET]
    gamma = fparams[F_DISCOUNT]
    n_cells = target_cdf.shape[0]
    out = np.zeros((actions.shape[0], n_pairs), dtype=np.float64)
    vbuf = np.empty_like(root_bits)
    gaps = np.zeros(1, dtype=np.int64)
    mass = np.zeros(1, dtype=np.float64)
    base = np.zeros(1, dtype=np.uint64)
    rng = np.zeros(1, dtype=np.uint64)
    base[0] = np.uint64(seed)
    cand_r = cand_cells // cols
    cand_c = cand_cells - cand_r * cols
    goals = goal_table(n_cells, kind == ROLLOUT_GREEDY)
    for k in range(n_pairs):
        pair_seed = next_u64(base)  # the k-th pair's stream, shared by every action
        for j in range(actions.shape[0]):
            rng[0] = pair_seed
            t = np.searchsorted(target_cdf, uniform(rng), side="right")
            if t >= n_cells:
                t = n_cells - 1
            tr = t // cols
            tc = t - tr * cols
            vbuf[:] = root_bits
            gaps[0] = 0
            mass[0] = 0.0
            nr, nc, b, rew, found = step_rule(root_r, root_c, actions[j], root_b, tr, tc, rows, cols, cost, r_time,
                                              r_target, True)
            if found:
                out[j, k] = rew + credit_plain(nr, nc, rows, cols, vbuf, op, ball_dr, ball_dc, ball_w)
                continue
            rew += credit(nr, nc, rows, cols, vbuf, op, ball_dr, ball_dc, ball_w, gaps,
                          gap_penalty > 0.0, probs, mass, expected)
            if home_terminal(nr, nc, b, sr, sc, margin) or max_depth <= 1:
                out[j, k] = rew
                continue
            out[j, k] = rew + gamma * rollout(nr, nc, b, vbuf, tr, tc, max_depth - 1, iparams, fparams, op,
                                              ball_dr, ball_dc, ball_w, kind, mdp_policy, cand_cells,
                                              cand_values, cand_r, cand_c, epsilon, tail, gap_penalty, gaps, gap_rollout,
                                              probs, mass, open_mass, expected, rng, root_bits, goals)
    return out


@njit(cache=True, error_model="numpy")
def mdp_value_iteration(rows: int, cols: int, sr: int, sc: int, target: int, battery_max: int,
                        cost: int, margin: int, r_time: float, r_target: float,
                        gamma: float) -> np.ndarray:
    """Optimal policy of the position x battery MDP with a known target (no sensing, no operator reward).

    Returns int8 (battery_max + 1, rows * cols): the action at each battery level and cell.
    Terminal: the target is reached or battery - manhattan(cell, start) <= margin (value 0).
    """
    n = rows * cols
    tr = target // cols
    tc = target - tr * cols
    policy = np.full((battery_max + 1, n), 4, dtype=np.int8)
    values = np.zeros((battery_max + 1, n), dtype=np.float64)
    for b in range(battery_max + 1):
        for i in range(n):
            r = i // cols
            c = i - r * cols
            if i == target or home_terminal(r, c, b, sr, sc, margin):
                continue  # terminal: value 0
            best = -np.inf
            best_a = 4
            for a in range(5):
                nr, nc, nb, q, found = step_rule(r, c, a, b, tr, tc, rows, cols, cost, r_time, r_target, True)
                if not found and nb >= 0 and not home_terminal(nr, nc, nb, sr, sc, margin):
                    q += gamma * values[nb, nr * cols + nc]
                if q > best + 1e-12:
                    best = q
                    best_a = a
            values[b, i] = best
            policy[b, i] = best_a
    return policy
