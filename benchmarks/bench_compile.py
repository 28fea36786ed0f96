"""What the first run compiles, and how long each function takes (numba's compile events).

Run: ``NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/bench_compile.py [CONTROLLER [SCENARIO]]``
(prints figures; nothing is asserted; give an empty cache folder, or it measures loading). One
short compiled trial (default ``pd`` on ``paper``); per function: the time inside its own
compilation (``own``: its typing, lowering, LLVM optimisation and code emission, which for a
function that calls others includes re-optimising and emitting the code it links in) and with
the functions it compiled on the way (``with callees``).
"""

from __future__ import annotations

import sys
import time

from numba.core import event


def main() -> None:
    controller = sys.argv[1] if len(sys.argv) > 1 else "pd"
    scenario = sys.argv[2] if len(sys.argv) > 2 else "paper"
    with event.install_recorder("numba:compile") as rec:
        t0 = time.perf_counter()
        from pmarm.experiment import Scenario, run_trials

        sc = Scenario.named(scenario)
        run_trials(sc.replace(T=0.2, rho=0.1, trials=1), controller)
        total = time.perf_counter() - t0
    stack, rows = [], {}
    for ts, ev in rec.buffer:
        fn = ev.data["dispatcher"].py_func
        key = f"{fn.__module__}.{fn.__qualname__}"
        if ev.is_start:
            stack.append([key, ts, 0.0])
            continue
        name, start, inner = stack.pop()
        took = ts - start
        if stack:
            stack[-1][2] += took
        row = rows.setdefault(name, [0, 0.0, 0.0])
        row[0] += 1
        row[1] = max(row[1], took)
        row[2] += took - inner
    print(f"{controller} on {scenario}: {total:.1f} s to the trial's end, "
          f"{sum(r[0] for r in rows.values())} signatures compiled")
    print(f"{'own':>7s} {'with callees':>12s}  signatures  function")
    for name, (n, inclusive, own) in sorted(rows.items(), key=lambda kv: -kv[1][2])[:30]:
        print(f"{own:7.2f} {inclusive:12.2f}  {n:10d}  {name}")


if __name__ == "__main__":
    main()
