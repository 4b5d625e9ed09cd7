"""``iltl demo``: the whole pipeline on the built-in grid world, with the paper's formula.

1. the model (a noisy grid world whose hazard and goal end the task,
   :func:`toolkit.domains.exits_gridworld`), written as ``.pomdp`` and read back;
2. the paper's example constraint ``F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)``, translated
   to an LDBA and drawn as SVG;
3. the constrained learner (the paper's Algorithm 1, corrected);
4. the learned policy and a hand-written go-to-goal policy, each verified exactly (sound bounds
   on the explored belief graph) and by Monte Carlo (a sound 99% interval, and the horizon
   rule's estimate, named as one), with their discounted rewards, in one summary table. The
   verdict that compares the two policies rests on sound bounds only.

Everything is seeded; ``--budget`` bounds the learning time.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.cassandra import read_pomdp, write_pomdp
from toolkit.domains import exits_gridworld
from toolkit.model import POMDP
from toolkit.policy import BeliefPolicy

FORMULA = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"
#: Monte Carlo: steps per run at most (a run stops once decided: goal or hazard reached and
#: the automaton's jump, if any, taken) and the horizon rule's window for the estimate.
HORIZON, WINDOW = 1000, 100


def go_to_goal(model: POMDP, width: int = 4, goal: tuple[int, int] = (3, 3)) -> BeliefPolicy:
    """Head for the goal from the most likely cell: north first, then east, then stay."""
    north, east, stay = (model.action_index(a) for a in ("north", "east", "stay"))

    def batch(B: np.ndarray) -> np.ndarray:
        cell = np.argmax(np.atleast_2d(B), axis=1)
        x, y = cell % width, cell // width
        return np.where(y < goal[1], north, np.where(x < goal[0], east, stay))

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch=batch, name="go-to-goal")


def _row(name: str, ex: Any, mc: Any, rew: Any) -> str:
    exact = f"[{ex.lower:.4f}, {ex.upper:.4f}]"
    monte = f"[{mc.lower:.4f}, {mc.upper:.4f}]"
    return (f"   {name:<12} {exact:<18} {monte:<18} {mc.estimate:>9.4f}   "
            f"{rew.mean:>8.3f} ± {rew.upper - rew.mean:.3f}")


def sound_bounds(ex: Any, mc: Any) -> tuple[float, float]:
    """The exact bounds intersected with the Monte Carlo sound interval (99% confidence)."""
    return max(ex.lower, mc.lower), min(ex.upper, mc.upper)


def agree(ex: Any, mc: Any) -> bool:
    """Whether the exact bounds and the Monte Carlo sound interval overlap (they must, unless
    the 1% chance of a Monte Carlo miss came up, or something is wrong)."""
    lo, hi = sound_bounds(ex, mc)
    return lo <= hi


def verdict(a_ex: Any, a_mc: Any, b_ex: Any, b_mc: Any) -> str:
    """How policy a compares with policy b on P(phi), from sound bounds only: the exact bounds,
    else the exact bounds intersected with the Monte Carlo sound intervals. The Monte Carlo
    estimates (the horizon rule) never decide it."""
    if a_ex.lower > b_ex.upper:
        return "satisfies phi more often than the hand-written one (exact bounds disjoint)"
    if a_ex.upper < b_ex.lower:
        return "satisfies phi LESS often than the hand-written one (exact bounds disjoint)"
    (al, au), (bl, bu) = sound_bounds(a_ex, a_mc), sound_bounds(b_ex, b_mc)
    how = "sound bounds disjoint: exact and Monte Carlo, 99% confidence each"
    if al > bu:
        return f"satisfies phi more often than the hand-written one ({how})"
    if au < bl:
        return f"satisfies phi LESS often than the hand-written one ({how})"
    return ("and the hand-written one are not told apart on P(phi) by sound bounds (the "
            f"horizon-rule estimates {a_mc.estimate:.4f} and {b_mc.estimate:.4f} are heuristics)")


def run_demo(seed: int = 0, budget: float = 20.0, output: Path | None = None,
             runs: int = 2000) -> int:
    from automata.draw import available_renderers, render
    from automata.ldba import check_ldba
    from automata.syntax import parse
    from automata.translator import translate
    from toolkit.evaluate import discounted_return
    from toolkit.learner import learn
    from toolkit.product import product
    from verification.exact import verify_exact
    from verification.montecarlo import verify_montecarlo

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    model = exits_gridworld()
    print(f"iltl demo: learn and verify a policy under an iLTL constraint (seed {seed})\n")
    print(f"1. model    {model}")
    print(f"            hazard = {[model.states[i] for i in model.region('hazard')]}, "
          f"goal = {[model.states[i] for i in model.region('goal')]} (both absorbing); "
          "noisy position readings except at landmarks, hazard and goal")
    with tempfile.TemporaryDirectory() as tmp:
        where = output or Path(tmp)
        where.mkdir(parents=True, exist_ok=True)
        path = where / "gridworld.pomdp"
        write_pomdp(model, path)
        same = read_pomdp(path).allclose(model, atol=0.0)
        print("            written as .pomdp and read back: "
              f"{'identical' if same else 'DIFFERENT'}")

        phi = parse(FORMULA)
        ldba = translate(phi)
        check_ldba(ldba)
        print(f"2. formula  {phi}")
        print(f"   LDBA     {ldba.n_states} states, {len(ldba.epsilon_edges)} epsilon-jumps, "
              f"accepting {sorted(ldba.accepting)} (the paper's figure)")
        if available_renderers():
            svg = where / "ldba.svg"
            render(ldba, svg)
            print(f"            diagram: {svg if output else 'ldba.svg (use -o DIR to keep it)'}")
        prod = product(model, ldba)

        print(f"3. learn    Algorithm 1, model-based, budget {budget:g} s ...")
        res = learn(prod, rng=rng, max_seconds=budget)
        print(f"            {res.summary()}")
        if output:
            res.policy.save(where / "policy.json")
            print(f"            saved {where / 'policy.json'}")

        exact_seconds = min(5.0, max(1.0, budget / 4))
        print(f"4. verify   exact (budget {exact_seconds:g} s each) and Monte Carlo ({runs} runs, "
              f"up to {HORIZON} steps)")
        print(f"   {'policy':<12} {'P(phi) exact':<18} {'P(phi) MC 99%':<18} "
              f"{'MC est.*':>9}   {'discounted reward':>17}")
        ok = same
        rows = []
        for name, pol in (("learned", res.policy), ("go-to-goal", go_to_goal(model))):
            ex = verify_exact(prod, pol, max_seconds=exact_seconds, max_nodes=50_000,
                              compare_max=False)
            mc = verify_montecarlo(prod, pol, rng=rng, runs=runs, horizon=HORIZON,
                                   window=WINDOW)
            rew = discounted_return(prod, pol, rng=rng, runs=500, horizon=150)
            rows.append((name, ex, mc, rew))
            print(_row(name, ex, mc, rew))
    print("   exact: sound bounds from the belief graph explored within the budget (the "
          "unexplored part counted as failing, then as satisfying);")
    print("   MC 99%: a sound 99% confidence interval from runs of the true POMDP, each decided "
          "exactly (goal or hazard reached: the belief no longer changes) or, if not within "
          f"{HORIZON} steps, counted as failing for the lower end and as satisfying for the upper;")
    print("   *MC est.: an estimate, not a bound: the undecided runs judged by the horizon rule "
          f"(an accepting LDBA state in the last {WINDOW} of {HORIZON} steps); reward: mean "
          "discounted return of 500 runs.")
    for name, ex, mc, _ in rows:
        if not agree(ex, mc):
            ok = False
            print(f"   WARNING: for the {name} policy the exact bounds and the Monte Carlo "
                  "interval do not overlap")
    (_, l_ex, l_mc, _), (_, h_ex, h_mc, _) = rows
    print(f"   the learned policy {verdict(l_ex, l_mc, h_ex, h_mc)}.")
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0 if ok else 1
