"""Memory of running a learned policy's controller on RockSample(7,8): T stays sparse.

Run: .venv/bin/python benchmarks/learned_memory.py [--steps N] [--runs R] [--seconds S]
Learns a small policy for ``F (b["st"] > 0.5)`` on RockSample(7,8) (12,545 states, 13
actions; a dense ``T[a]`` would be 12,545 x 12,545 doubles, 1.26 GB per action), then runs its
executed controller (``LearnedPolicy.controller()``, whose memory tracks the belief with the
Bayes filter of :func:`toolkit.belief.update_rows`) along simulated runs. Prints the most
memory one choice and one filter step allocate (tracemalloc; the first choice also builds the
policy's index of recorded beliefs, once), what the controller holds afterwards (its
memoised beliefs), and the process's peak RSS (``resource.getrusage``), against the size of
one dense ``T[a]``.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from typing import Any

import numpy as np

from automata.translator import translate
from toolkit.domains import rocksample
from toolkit.learner import learn
from toolkit.product import product
from toolkit.simulate import Simulator


def _rss_mb() -> float:
    """Peak resident set size of this process so far, in MB (ru_maxrss is KiB on Linux)."""
    scale = 1.0 if sys.platform == "darwin" else 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 1e6


def _run(ctrl: Any, model: Any, prod: Any, sim: Simulator, steps: int, runs: int,
         rng: np.random.Generator) -> tuple[int, list[int], list[int]]:
    """Steps the controller along ``runs`` simulated runs (tracemalloc running): the number
    of steps, and per step the most memory its choice (``act``) and its filter step
    (``next_memory``, the Bayes update) allocated on top of what was held before."""
    done, acts, filters = 0, [], []
    for _ in range(runs):
        s = int(sim.initial_states(1, rng)[0])
        b, q, m = model.p0, prod.initial_state, ctrl.memory0
        for _ in range(steps):
            before = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            a = ctrl.act(b, q, m)
            acts.append(tracemalloc.get_traced_memory()[1] - before)
            out = sim.step(s, a, rng)
            s, o = int(out.state[0]), int(out.observation[0])
            before = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            m = ctrl.next_memory(m, a, o)  # the controller's own Bayes filter step
            filters.append(tracemalloc.get_traced_memory()[1] - before)
            done += 1
    return done, acts, filters


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60, help="steps per run (default 60)")
    ap.add_argument("--runs", type=int, default=5, help="simulated runs (default 5)")
    ap.add_argument("--seconds", type=float, default=5.0, help="learning budget (default 5)")
    args = ap.parse_args()

    model = rocksample(7, 8)
    prod = product(model, translate('F (b["st"] > 0.5)'))
    S = model.n_states
    dense_T_mb = S * S * 8 / 1e6
    rss_model = _rss_mb()
    pol = learn(prod, rng=np.random.default_rng(0), max_seconds=args.seconds,
                max_nodes=200).policy
    rss_learned = _rss_mb()
    ctrl = pol.controller()
    sim = Simulator(model)
    rng = np.random.default_rng(1)
    tracemalloc.start()
    t = time.perf_counter()
    steps, acts, filters = _run(ctrl, model, prod, sim, args.steps, args.runs, rng)
    seconds = time.perf_counter() - t
    held = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    rss_after = _rss_mb()
    rows = [
        ("model", f"RockSample(7,8): {S} states, {model.n_actions} actions, T sparse: "
                  f"{model.is_sparse}, nnz(T) {model.nnz:,}"),
        ("dense T[a] would be", f"{dense_T_mb:,.1f} MB per action"),
        ("controller steps", f"{steps} in {seconds:.2f} s"),
        ("first choice (builds the node index)", f"{acts[0] / 1e6:,.3f} MB (traced, once)"),
        ("largest later choice (act)", f"{max(acts[1:], default=0) / 1e6:,.3f} MB (traced)"),
        ("largest filter step (next_memory)", f"{max(filters) / 1e6:,.3f} MB (traced)"),
        ("held by the controller after", f"{held / 1e6:,.2f} MB (node index, memoised beliefs)"),
        ("peak RSS after loading", f"{rss_model:,.1f} MB"),
        ("peak RSS after learning", f"{rss_learned:,.1f} MB"),
        ("peak RSS after stepping", f"{rss_after:,.1f} MB"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    worst = max(max(filters), max(acts[1:], default=0))
    verdict = "none" if worst < dense_T_mb * 1e6 / 100 else "POSSIBLY ONE"
    print(f"{'dense S x S array':<{width}}  {verdict} (a step allocates {worst / 1e6:.2f} MB, "
          f"{worst / (dense_T_mb * 1e6):.1e} of a dense T[a])")


if __name__ == "__main__":
    main()
