"""Shared by the benchmarks: what each side of a comparison is, and the ratio between them.

Every row records in ``extra_info`` what it is (``side``) and on how many
threads it runs (``threads``). A comparison's later row (the files put the
Rust row first) also records ``ratio_vs_<role>``: its fastest round over the
fastest round of that earlier row of the same comparison, in the same run,
and ``ratio_means`` saying which sides those are. With ``-s`` each ratio is
also printed. Under ``--benchmark-disable`` there are no timings, so no ratio.
"""

from __future__ import annotations

from typing import Any

__all__ = ["best_s", "record"]

#: (comparison, role) -> (fastest round in s, side)
_BEST: dict[tuple[str, str], tuple[float, str]] = {}


def best_s(benchmark: Any) -> float | None:
    """The fastest round in seconds, or None when not timed (``--benchmark-disable``)."""
    stats = getattr(benchmark, "stats", None)
    if stats is None or not stats.stats.min:
        return None
    return float(stats.stats.min)


def record(
    benchmark: Any,
    comparison: str,
    role: str,
    side: str,
    threads: int,
    against: tuple[str, ...] = (),
) -> None:
    """Note this row's side and threads; against earlier rows of ``comparison``, the ratio.

    Parameters
    ----------
    benchmark : pytest_benchmark.fixture.BenchmarkFixture
        The row's fixture, after it ran.
    comparison : str
        Rows with the same ``comparison`` ran on the same inputs and did the same work.
    role : str
        This row's short name within the comparison (``rust1``, ``reference``, ...).
    side : str
        What it is, e.g. ``"reference: NumPy + Python loop per ping"``.
    threads : int
        Threads it runs on.
    against : tuple of str
        Roles to divide by: ``ratio_vs_<role> = this row's time / that row's time``.
    """
    benchmark.extra_info["side"] = side
    benchmark.extra_info["threads"] = threads
    t = best_s(benchmark)
    if t is None:
        return
    _BEST[(comparison, role)] = (t, side)
    for other in against:
        if (comparison, other) not in _BEST:
            continue
        t_other, other_side = _BEST[(comparison, other)]
        ratio = t / t_other
        benchmark.extra_info[f"ratio_vs_{other}"] = round(ratio, 2)
        means = f"fastest round of '{side}' / fastest round of '{other_side}'"
        benchmark.extra_info.setdefault("ratio_means", []).append(means)
        print(f"\n[{comparison}] {ratio:.2f} = {means}")
