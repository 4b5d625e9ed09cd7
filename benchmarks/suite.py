"""The constrained-learning benchmark suite (issue 12): one table, the learner beside the peers.

For each task (model, iLTL formula) it runs, one after the other on the same machine:

* ``reference`` -- the task's hand-written policy (``toolkit.domains``);
* ``learner`` -- the model-based learner in its learn-verify-refine loop
  (:func:`verification.refine.learn_verified`, ``--budget`` seconds for learning and exact
  verification together);
* ``sample-based`` (``--sample-based``) -- the same loop with ``mode="sample-based"`` and the
  filter model estimated from simulator data (no access to T and O); its simulator steps are
  counted (the estimate's draws plus the learner's);
* ``pomcp`` -- the online MCTS baseline on the product belief MDP (:class:`toolkit.pomcp.POMCP`,
  reward 1 on acceptance, ``--pomcp-seconds`` per decision).

Columns: exact = sound bounds on the policy's satisfaction probability (exact verification,
frontier rejecting / accepting; POMCP is online and gets none); MC = the share of runs that
reach an accepting decision within ``--horizon`` steps, with its sound 99% interval (runs not
decided within the horizon count as failures for the lower end, successes for the upper);
reward = discounted return estimate (mean over runs of ``--horizon`` steps, with its 99%
interval); seconds = the policy's learning (learner rows) or the whole row.

    .venv/bin/python benchmarks/suite.py                     # all tasks, 120 s budget
    .venv/bin/python benchmarks/suite.py --tasks localise,reachavoid --budget 60
    .venv/bin/python benchmarks/suite.py --sample-based --json suite.json

Machines are shared and noisy: the header prints the load average and the command.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from automata.translator import translate
from toolkit.domains.localise import hunter_reference, localise, localise_formula
from toolkit.domains.patrol import PATROL_FORMULA, patrol, patrol_reference
from toolkit.domains.reachavoid import REACHAVOID_FORMULA, reachavoid, reachavoid_reference
from toolkit.domains.suite import (
    ROCKSAMPLE_SAFE_FORMULA,
    TAG_SAFE_FORMULA,
    rocksample_safe,
    rocksample_safe_reference,
    tag_safe,
    tag_safe_reference,
)
from toolkit.evaluate import discounted_return
from toolkit.learner import LearnerConfig
from toolkit.model import POMDP
from toolkit.pomcp import POMCP
from toolkit.product import Product, product
from verification.exact import verify_exact
from verification.montecarlo import verify_montecarlo
from verification.refine import learn_verified


@dataclass(frozen=True)
class Task:
    name: str
    model: Callable[[], POMDP]
    formula: Callable[[POMDP], str]
    reference: Callable[[POMDP], Any]
    estimate: bool = True  # the estimated filter model is dense (S x S per action)


TASKS = {
    "localise": Task("localise", localise, lambda m: localise_formula(16), hunter_reference),
    "rocksample-safe": Task("rocksample-safe", rocksample_safe,
                            lambda m: ROCKSAMPLE_SAFE_FORMULA, rocksample_safe_reference,
                            estimate=False),
    "tag-safe": Task("tag-safe", tag_safe, lambda m: TAG_SAFE_FORMULA, tag_safe_reference),
    "reachavoid": Task("reachavoid", reachavoid, lambda m: REACHAVOID_FORMULA,
                       reachavoid_reference),
    "patrol": Task("patrol", patrol, lambda m: PATROL_FORMULA, patrol_reference),
}


def _figures(P: Product, policy: Any, args: argparse.Namespace, rng: np.random.Generator,
             exact: Any = None, reward: bool = True) -> dict[str, Any]:
    """Exact bounds (unless given or skipped), Monte Carlo success and reward of a policy."""
    mc_rng, r_rng = rng.spawn(2)
    out: dict[str, Any] = {}
    if exact is None and args.verify_seconds > 0:
        exact = verify_exact(P, policy, max_seconds=args.verify_seconds,
                             max_nodes=args.verify_nodes, compare_max=False)
    if exact is not None:
        out.update(lower=float(exact.lower), upper=float(exact.upper),
                   verified_nodes=int(exact.nodes or 0))
    mc = verify_montecarlo(P, policy, rng=mc_rng, runs=args.runs, horizon=args.horizon)
    out.update(mc_lower=float(mc.lower), mc_upper=float(mc.upper), mc_runs=int(mc.runs or 0))
    if reward:
        rw = discounted_return(P, policy, rng=r_rng, runs=args.reward_runs, horizon=args.horizon)
        out.update(reward=float(rw.mean), reward_half_width=float(rw.upper - rw.mean))
    return out


def _learner_row(P: Product, args: argparse.Namespace, rng: np.random.Generator,
                 **options: Any) -> dict[str, Any]:
    learn_rng, fig_rng = rng.spawn(2)
    t = time.perf_counter()
    res = learn_verified(P, rng=learn_rng, max_seconds=args.budget, **options)
    secs = time.perf_counter() - t
    row = _figures(P, res.policy, args, fig_rng, exact=res.verified)
    row.update(seconds=secs, estimate=float(res.learned.graph_satisfaction),
               rounds=len(res.rounds), stopped=res.stopped, learner_beliefs=res.learned.nodes)
    if options.get("filter_model") == "estimated":
        m = P.model  # the estimate's draws per (s, a), then the learner's own
        row["simulator_steps"] = int(m.n_states * m.n_actions * LearnerConfig().estimate_samples
                                     + res.learned.records)
    return row


def _pomcp_row(P: Product, args: argparse.Namespace, rng: np.random.Generator) -> dict[str, Any]:
    plan_rng, fig_rng = rng.spawn(2)
    planner = POMCP(P, rng=plan_rng, simulations=None, seconds=args.pomcp_seconds,
                    depth=args.horizon)
    t = time.perf_counter()
    row = _pomcp_mc(P, planner, args, fig_rng)
    row["seconds"] = time.perf_counter() - t
    return row


def _pomcp_mc(P: Product, planner: POMCP, args: argparse.Namespace,
              rng: np.random.Generator) -> dict[str, Any]:
    mc = verify_montecarlo(P, planner, rng=rng, runs=args.pomcp_runs, horizon=args.horizon)
    return {"mc_lower": float(mc.lower), "mc_upper": float(mc.upper), "mc_runs": int(mc.runs or 0)}


def _fmt(row: dict[str, Any]) -> str:
    exact = (f"[{row['lower']:.4f}, {row['upper']:.4f}]" if "lower" in row else "-")
    mc = f"[{row['mc_lower']:.3f}, {row['mc_upper']:.3f}] ({row['mc_runs']})"
    rw = (f"{row['reward']:.2f} ± {row['reward_half_width']:.2f}" if "reward" in row else "-")
    extra = []
    if "estimate" in row:
        extra.append(f"estimate {row['estimate']:.4f}, {row['rounds']} rounds ({row['stopped']})")
    if "simulator_steps" in row:
        extra.append(f"{row['simulator_steps']:,} simulator steps")
    return (f"| {row['task']} | {row['policy']} | {row['states']} | {exact} | {mc} | {rw} | "
            f"{row['seconds']:.0f} | {'; '.join(extra)} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated task names")
    ap.add_argument("--budget", type=float, default=120.0,
                    help="learner budget (learning + exact verification rounds), seconds")
    ap.add_argument("--verify-seconds", type=float, default=60.0,
                    help="exact verification of the reference policy, seconds")
    ap.add_argument("--verify-nodes", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=1000, help="Monte Carlo runs per policy")
    ap.add_argument("--reward-runs", type=int, default=300)
    ap.add_argument("--horizon", type=int, default=100, help="H: steps per run")
    ap.add_argument("--pomcp-runs", type=int, default=30)
    ap.add_argument("--pomcp-seconds", type=float, default=0.2, help="POMCP time per decision")
    ap.add_argument("--no-pomcp", action="store_true")
    ap.add_argument("--sample-based", action="store_true",
                    help="also the sample-based learner with an estimated filter model")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    args = ap.parse_args(argv)
    names = [t.strip() for t in args.tasks.split(",") if t.strip()]
    unknown = [n for n in names if n not in TASKS]
    if unknown:
        print(f"suite.py: unknown task {unknown[0]!r} (tasks: {', '.join(TASKS)})", file=sys.stderr)
        return 2
    print(f"# command: {' '.join(sys.argv)}")
    print(f"# load average at start: {os.getloadavg()}")
    print("| task | policy | states | exact [lower, upper] | MC success within H [99% interval]"
          " (runs) | discounted reward | seconds | notes |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    rng = np.random.default_rng(args.seed)
    for name in names:
        task = TASKS[name]
        model = task.model()
        P = product(model, translate(task.formula(model)))
        kinds = ["reference", "learner"]
        if args.sample_based and task.estimate:
            kinds.append("sample-based")
        if not args.no_pomcp:
            kinds.append("pomcp")
        for kind in kinds:
            row = {"task": name, "policy": kind, "states": model.n_states,
                   **_row(kind, task, model, P, args, rng.spawn(1)[0])}
            rows.append(row)
            print(_fmt(row), flush=True)
    print(f"# load average at end: {os.getloadavg()}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(rows, f, indent=1)
    return 0


def _row(kind: str, task: Task, model: POMDP, P: Product, args: argparse.Namespace,
         rng: np.random.Generator) -> dict[str, Any]:
    """One row of the table: the figures of one policy kind on one task."""
    if kind == "reference":
        t = time.perf_counter()
        row = _figures(P, task.reference(model), args, rng)
        row["seconds"] = time.perf_counter() - t
        return row
    if kind == "learner":
        return _learner_row(P, args, rng)
    if kind == "sample-based":
        return _learner_row(P, args, rng, mode="sample-based", filter_model="estimated")
    return _pomcp_row(P, args, rng)


if __name__ == "__main__":
    raise SystemExit(main())
