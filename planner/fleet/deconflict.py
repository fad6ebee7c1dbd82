"""Deconfliction, a rule of the fleet engine: two airborne aircraft are never in one cell at one step.

Each step the engine asks every aircraft for a move, then resolves the moves here before any is
flown. Resolution order (not the observation order, which is the fleet's fixed order):
aircraft on the way home first (least battery slack first, then fleet order), then searching
aircraft (fleet order), then aircraft waiting on the ground to launch (fleet order).

An aircraft may not enter a cell already claimed this step, nor the cell of an airborne aircraft
not yet resolved (so staying put is always possible, and no two aircraft swap cells). What
happens to a request for a taken cell:

- a searching aircraft holds its cell (the engine flies "stay");
- an aircraft on the ground keeps waiting (it launches at a later step);
- an aircraft on the way home takes its other shortest move home if that is free; when a
  searching aircraft sits on its way it is pushed: the searcher flies its own request if that
  leaves the cell, else the first free move in action order (never back into the returning
  aircraft's cell); only when no such move exists does the returning aircraft hold.

Aircraft on the ground (before launch, landed, swapping) are in no cell: several may share a
launch point. ``blocked`` cells (the engine's: an aircraft out of the search where it was last
known, the launch cell a flown aircraft hovers over) are kept for that one aircraft. ``strict``
(a fleet flown live, where legs are flown at once and one may stop short): no aircraft enters a
cell another airborne aircraft was in at the start of the step, so nobody follows into a cell
being left nor pushes a searcher; the K - 1 holds of the return reserve are then not a guarantee. An aircraft one move from its launch cell on the way home always lands: it is on
the ground at the end of that step, whoever flies over the launch point.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from planner.model import ACTION_DELTAS, N_ACTIONS

STAY = 4
Cell = tuple[int, int]


@dataclass(frozen=True)
class Request:
    """One aircraft's wish for a step: where it is (None on the ground), what it asks, its role."""

    index: int
    cell: Cell | None  # None: on the ground at ``pad`` waiting to launch
    action: int  # the requested action (for the way home: the preferred shortest move)
    role: str  # "return", "search" or "launch"
    pad: Cell | None = None  # the launch cell (role "launch"), or home (role "return")
    slack: int = 0  # battery beyond the way home and margin (role "return")


@dataclass(frozen=True)
class Resolved:
    """The move the engine commands: an action, or None (stays on the ground); how it came about."""

    action: int | None
    cell: Cell | None
    held: bool = False  # the request was for a taken cell (hold, wait, or another move home)
    displaced: bool = False  # pushed out of its cell by an aircraft on the way home


def move(shape: tuple[int, int], cell: Cell, action: int) -> Cell:
    """The cell reached from ``cell`` by ``action``, clamped to the grid (as ``SearchProblem.move``)."""
    dr, dc = ACTION_DELTAS[int(action)]
    return (min(max(cell[0] + int(dr), 0), shape[0] - 1), min(max(cell[1] + int(dc), 0), shape[1] - 1))


def home_moves(cell: Cell, home: Cell) -> list[int]:
    """The actions that shorten the way ``home`` (Manhattan), the longer axis first, rows on ties."""
    dr, dc = home[0] - cell[0], home[1] - cell[1]
    row = [1 if dr > 0 else 0] if dr else []
    col = [3 if dc > 0 else 2] if dc else []
    return row + col if abs(dr) >= abs(dc) else col + row


class _Board:
    """The cells claimed so far this step and the airborne aircraft not yet resolved."""

    def __init__(self, shape: tuple[int, int], requests: Sequence[Request], strict: bool = False) -> None:
        self.shape = shape
        self.claimed: set[Cell] = set()
        self.waiting: dict[int, Cell] = {r.index: r.cell for r in requests if r.cell is not None}
        self.strict = strict  # never enter a cell another airborne aircraft was in at the start of the step
        self.start_cells = dict(self.waiting)
        self.out: dict[int, Resolved] = {}
        self.blocked: dict[Cell, int] = {}  # cell -> the one aircraft that may be there

    def free(self, index: int, cell: Cell, *, also_not: Cell | None = None) -> bool:
        """Whether aircraft ``index`` may enter ``cell`` now."""
        if cell in self.claimed or cell == also_not or self.blocked.get(cell, index) != index:
            return False
        if self.strict and any(c == cell for j, c in self.start_cells.items() if j != index):
            return False
        return all(c != cell for j, c in self.waiting.items() if j != index)

    def take(self, index: int, action: int | None, cell: Cell | None, **flags: bool) -> None:
        """Book aircraft ``index``'s move."""
        if cell is not None:
            self.claimed.add(cell)
        self.waiting.pop(index, None)
        self.out[index] = Resolved(action, cell, **flags)

    def escape(self, req: Request, blocked: Cell) -> int | None:
        """A move that takes searcher ``req`` out of its cell without entering ``blocked``: its own, else the first."""
        assert req.cell is not None
        order = [req.action] + [a for a in range(N_ACTIONS - 1) if a != req.action]
        for a in order:
            if a == STAY:
                continue
            cell = move(self.shape, req.cell, a)
            if cell != req.cell and self.free(req.index, cell, also_not=blocked):
                return a
        return None


def resolve(shape: tuple[int, int], requests: Sequence[Request], *,
            blocked: Mapping[Cell, int] | None = None, strict: bool = False) -> dict[int, Resolved]:
    """The commanded move of every aircraft of ``requests`` (module docstring for the rules);
    ``blocked``: cell -> the aircraft it is kept for (an aircraft out of the search where it was last
    known, a flown aircraft's launch cell); nobody else may enter it. ``strict`` (flown aircraft): no
    aircraft enters a cell another was in at the start of the step (no following, no pushing)."""
    board = _Board(shape, requests, strict)
    board.blocked = {(int(r), int(c)): int(i) for (r, c), i in (blocked or {}).items()}
    by_index = {r.index: r for r in requests}
    returning = sorted((r for r in requests if r.role == "return"), key=lambda r: (r.slack, r.index))
    for req in returning:
        _resolve_return(board, req, by_index)
    for req in sorted((r for r in requests if r.role == "search"), key=lambda r: r.index):
        if req.index in board.out:
            continue  # pushed already
        assert req.cell is not None
        cell = move(shape, req.cell, req.action)
        if board.free(req.index, cell):
            board.take(req.index, req.action, cell)
        else:
            board.take(req.index, STAY, req.cell, held=True)
    for req in sorted((r for r in requests if r.role == "launch"), key=lambda r: r.index):
        assert req.pad is not None
        cell = move(shape, req.pad, req.action)
        if board.free(req.index, cell):
            board.take(req.index, req.action, cell)
        else:
            board.take(req.index, None, None, held=True)
    return board.out


def _resolve_return(board: _Board, req: Request, by_index: dict[int, Request]) -> None:
    """An aircraft on the way home: a free shortest move, else push a searcher off it, else hold."""
    assert req.cell is not None and req.pad is not None
    moves = home_moves(req.cell, req.pad)
    lands = len(moves) == 1 and move(board.shape, req.cell, moves[0]) == req.pad
    if lands and (not board.strict or board.free(req.index, req.pad)):  # strict: a flown one hovers over its pad
        board.take(req.index, moves[0], None)  # lands: on the ground at the end of the step, in no cell
        board.out[req.index] = Resolved(moves[0], req.pad)
        return
    for k, a in enumerate(moves):
        cell = move(board.shape, req.cell, a)
        if board.free(req.index, cell):
            board.take(req.index, a, cell, held=k > 0 or a != req.action)
            return
    for a in moves if not board.strict else ():  # strict: nobody is pushed (that is following into its cell)
        cell = move(board.shape, req.cell, a)
        if cell in board.claimed:
            continue
        sitters = [j for j, c in board.waiting.items() if c == cell and j != req.index]
        if len(sitters) != 1 or by_index[sitters[0]].role != "search":
            continue
        searcher = by_index[sitters[0]]
        board.waiting.pop(req.index, None)  # its own cell is vacated, but not for the searcher
        esc = board.escape(searcher, req.cell)
        if esc is None:
            board.waiting[req.index] = req.cell
            continue
        board.take(req.index, a, cell, held=a != req.action)
        board.take(searcher.index, esc, move(board.shape, cell, esc), displaced=True, held=esc != searcher.action)
        return
    board.take(req.index, STAY, req.cell, held=True)
