"""The bottom tracked across pings (a Viterbi path), in plain Python.

The specification of ``rust/src/echo/track.rs``; the two agree exactly (the
same additions in the same order, the same tie rule), and the tests compare
them for equality.

Inputs, one batch of ``n`` pings in the order taken:

- ``offsets``: ``n + 1`` non-decreasing indices from 0 to ``len(position_m)``;
  ping ``i``'s candidates are ``position_m[offsets[i]:offsets[i + 1]]``
  (``K_i`` of them, possibly none);
- ``position_m``: the candidates' positions, metres;
- ``cost``: each candidate's emission cost (any sign: negative is better than
  no bottom);
- ``no_bottom_cost``: each ping's emission cost of "no bottom" (n values);
- ``jump_db_per_m`` (>= 0): the cost per metre of moving between candidates
  of consecutive pings;
- ``switch_db`` (>= 0): the cost of entering or leaving no bottom;
- ``lag``: ``None`` (decide on the whole batch: files) or ``L >= 0`` (decide
  ping ``i`` on pings ``0..min(i + L, n - 1)`` only: the live loop).

Every value is finite.

States of ping ``i``, in this order: its candidates ``0 .. K_i - 1``, then no
bottom (``K_i``). The cost of moving from state ``a`` of ping ``i - 1`` to
state ``b`` of ping ``i``:

- candidate to candidate: ``min(jump_db_per_m * |pos_b - pos_a|, 2 *
  switch_db)``, computed as ``j if j < 2 * switch_db else 2 * switch_db``;
- candidate to no bottom and no bottom to candidate: ``switch_db``;
- no bottom to no bottom: 0.

Why: a cloud, a fish or a spike that comes and goes loses to a bed that
stays, because taking it for one ping means leaving the bed and coming back
(two jumps) or, among no-bottom pings, entering and leaving it (``2 *
switch_db``): it must beat the alternative by that much. A step that persists
(a wall, a drop-off) is followed, because its jump is paid once and is capped
at ``2 * switch_db``, what a detour through one no-bottom ping would cost;
without the cap a step of many metres would cost more than any run of pings
at the new depth could repay, and the path would never take it. A step seen in
one ping only pays two jumps and is not followed.

The recursion: ``D[0][b] = e[0][b]`` and ``D[i][b] = m + e[i][b]`` with ``m``
the minimum over ``a`` of ``D[i - 1][a] + t(a, b)``, scanned in state order and
replaced only by a strictly smaller value (ties go to the first state); that
``a`` is ``b``'s backpointer. The best end state at ping ``j`` is the first
state of least ``D[j]``.

Decisions: with ``lag=None``, the path backtracked from the best end state of
ping ``n - 1``; with ``lag=L``, ping ``i``'s state is the one on the path
backtracked from the best end state of ping ``j = min(i + L, n - 1)``. ``L =
0`` is a causal filter (each ping's best end state); ``L >= n - 1`` is the
whole batch.

Output: int64, one per ping: the chosen candidate's index within its ping
(``0 .. K_i - 1``), or -1 for no bottom. ``n = 0`` gives an empty array.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["track"]


def _first_min(d: list[float]) -> int:
    """The first index of the least value."""
    arg = 0
    for k in range(1, len(d)):
        if d[k] < d[arg]:
            arg = k
    return arg


def track(
    offsets: Any,
    position_m: Any,
    cost: Any,
    no_bottom_cost: Any,
    jump_db_per_m: float,
    switch_db: float,
    lag: int | None = None,
) -> np.ndarray:
    """The tracked bottom of a batch of pings (module docstring).

    Inputs are taken as they are (the Rust core checks them); each is read as
    a list of Python numbers, so the arithmetic is float64's, operation by
    operation.

    Returns
    -------
    numpy.ndarray of int64, shape (n,)
        Each ping's chosen candidate within the ping, -1 for no bottom.
    """
    off = [int(k) for k in np.asarray(offsets)]
    pos = [float(x) for x in np.asarray(position_m, dtype=np.float64)]
    em = [float(x) for x in np.asarray(cost, dtype=np.float64)]
    nb = [float(x) for x in np.asarray(no_bottom_cost, dtype=np.float64)]
    jump_db_per_m, switch_db = float(jump_db_per_m), float(switch_db)
    n = len(off) - 1
    if n <= 0:
        return np.zeros(0, dtype=np.int64)
    cap = 2.0 * switch_db

    def t(i: int, a: int, b: int) -> float:
        """The cost of state ``a`` of ping ``i - 1`` to state ``b`` of ping ``i``."""
        ka, kb = off[i] - off[i - 1], off[i + 1] - off[i]
        if a < ka and b < kb:
            j = jump_db_per_m * abs(pos[off[i] + b] - pos[off[i - 1] + a])
            return j if j < cap else cap
        if a < ka or b < kb:
            return switch_db
        return 0.0

    back: list[list[int]] = [[]]  # back[i][b]: b's predecessor in ping i - 1
    d = [*em[off[0] : off[1]], nb[0]]
    end = [_first_min(d)]
    for i in range(1, n):
        kb = off[i + 1] - off[i]
        emit = [*em[off[i] : off[i + 1]], nb[i]]
        new, ptr = [], []
        for b in range(kb + 1):
            best, arg = d[0] + t(i, 0, b), 0
            for a in range(1, len(d)):
                v = d[a] + t(i, a, b)
                if v < best:
                    best, arg = v, a
            new.append(best + emit[b])
            ptr.append(arg)
        back.append(ptr)
        d = new
        end.append(_first_min(d))

    # The path back from the last ping's best end state, walked once: every
    # ping whose decision is made at the last ping (all of them with
    # lag=None) reads its state there.
    last = [0] * n
    s = end[n - 1]
    for k in range(n - 1, -1, -1):
        last[k] = s
        if k > 0:
            s = back[k][s]

    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        j = n - 1 if lag is None else min(i + lag, n - 1)
        if j == n - 1:
            s = last[i]
        else:  # the path back from ping j's best end state, to ping i
            s = end[j]
            for k in range(j, i, -1):
                s = back[k][s]
        out[i] = -1 if s == off[i + 1] - off[i] else s
    return out
