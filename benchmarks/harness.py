"""Tiny timing harness shared by the benchmark modules.

Every ``benchmarks/bench_*.py`` defines ``run(quick: bool) -> list[dict]``; each dict is one row with keys
``name`` (str), ``median_ms`` (float), optional ``target_ms`` (float, the goal from the issues), ``n`` (the
problem size), and ``note`` (str).  ``benchmarks/run.py`` collects and prints them.  These machines are noisy
(timings drift up to 1.8x between runs): report medians, compare only within one run.
"""

from __future__ import annotations

import statistics
import time
from typing import Callable


def median_ms(fn: Callable[[], object], repeat: int = 7, number: int | None = None, warmup: int = 1) -> float:
    """Median wall time of one call of ``fn`` in milliseconds over ``repeat`` batches of ``number`` calls.

    ``number`` defaults to as many calls as fill about 20 ms, so fast functions are not timer-bound.
    """
    for _ in range(warmup):
        fn()
    if number is None:
        number, elapsed = 1, 0.0
        while True:
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            elapsed = time.perf_counter() - t0
            if elapsed >= 0.02 or number >= 1 << 16:
                break
            number *= 2
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number * 1e3)
    return statistics.median(samples)


def row(name: str, median: float, target: float | None = None, n: int | None = None, note: str = "") -> dict:
    return {"name": name, "median_ms": float(median), "target_ms": target, "n": n, "note": note}
