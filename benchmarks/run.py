#!/usr/bin/env python3
"""Run every benchmark module (``benchmarks/bench_*.py``) and print one table.

    python benchmarks/run.py            # all, full size
    python benchmarks/run.py --quick    # smaller sizes, for a smoke run
    python benchmarks/run.py ttc sim    # only bench_ttc.py and bench_sim.py

Results also go to ``benchmarks/results/latest.json``.  Figures are medians; compare within one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("only", nargs="*", help="benchmark names (bench_NAME.py) to run; default all")
    ap.add_argument("--quick", action="store_true", help="smaller problem sizes")
    args = ap.parse_args(argv)
    paths = sorted(HERE.glob("bench_*.py"))
    if args.only:
        paths = [p for p in paths if p.stem[len("bench_"):] in args.only]
        if not paths:
            print(f"no benchmark named {' '.join(args.only)}", file=sys.stderr)
            return 2
    rows, failures = [], 0
    for path in paths:
        t0 = time.perf_counter()
        try:
            got = _load(path).run(quick=args.quick)
        except Exception as exc:  # one broken benchmark must not hide the others
            print(f"{path.name}: FAILED: {type(exc).__name__}: {exc}", file=sys.stderr)
            failures += 1
            continue
        for r in got:
            r["suite"] = path.stem[len("bench_"):]
        rows.extend(got)
        print(f"{path.name}: {len(got)} rows in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    w = max([len(r["name"]) for r in rows] + [10])
    print(f"\n{'suite':<8} {'benchmark':<{w}} {'n':>7} {'median ms':>11} {'target ms':>10}  status  note")
    for r in rows:
        tgt = r.get("target_ms")
        status = "" if tgt is None else ("ok" if r["median_ms"] <= tgt else "SLOW")
        n = "" if r.get("n") is None else str(r["n"])
        print(f"{r['suite']:<8} {r['name']:<{w}} {n:>7} {r['median_ms']:>11.3f} "
              f"{'' if tgt is None else f'{tgt:.1f}':>10}  {status:<6}  {r.get('note', '')}")
    out = HERE / "results"
    out.mkdir(exist_ok=True)
    meta = {"when": time.strftime("%Y-%m-%dT%H:%M:%S"), "python": platform.python_version(),
            "machine": platform.machine(), "processor": platform.processor(), "quick": args.quick}
    (out / "latest.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
