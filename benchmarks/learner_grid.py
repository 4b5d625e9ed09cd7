"""The constrained learner on the noisy grid world, against the north-then-east heuristic.

Learns a policy for the paper's formula on ``toolkit.domains.gridworld()`` (16 states, noisy
position sensor with two landmarks) and judges it and the heuristic the same way: satisfaction
by ``verification.montecarlo.verify_montecarlo`` (horizon 200, the policy's own controller,
epsilon-moves resolved by the verifier for both) and discounted reward by batched rollouts.

    .venv/bin/python benchmarks/learner_grid.py [--seconds 25] [--runs 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from automata.translator import translate
from toolkit import belief
from toolkit.domains import gridworld
from toolkit.learner import learn
from toolkit.policy import BeliefPolicy, Controller, as_controller
from toolkit.product import Product, product
from toolkit.simulate import Simulator
from verification.montecarlo import verify_montecarlo

PAPER = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


def heuristic(model: Any) -> BeliefPolicy:
    """North, then east, from the most likely cell; stay at the goal (batched)."""
    idx = {a: model.action_index(a) for a in ("north", "east", "stay")}

    def batch(B: np.ndarray) -> np.ndarray:
        cell = np.argmax(np.atleast_2d(B), axis=1)
        x, y = cell % 4, cell // 4
        return np.where(y < 3, idx["north"], np.where(x < 3, idx["east"], idx["stay"]))

    return BeliefPolicy(lambda b: int(batch(b)[0]), batch=batch)


def discounted_reward(P: Product, ctrl: Controller, runs: int, horizon: int,
                      rng: np.random.Generator) -> tuple[float, float]:
    """Mean discounted reward of ``runs`` rollouts (and its standard error); the controller
    picks model actions only (epsilon-moves by the verifier) or its own epsilon-moves."""
    m = P.model
    A = m.n_actions
    sim = Simulator(m)
    s = sim.initial_states(runs, rng)
    B = np.tile(m.p0, (runs, 1))
    q = np.full(runs, P.initial_state)
    mem = [ctrl.memory0] * runs
    total, g = np.zeros(runs), 1.0
    for _ in range(horizon):
        if ctrl.vectorised:
            acts = ctrl.act_batch(B, q)
        else:
            acts = np.empty(runs, dtype=np.int64)
            for i in range(runs):
                a = ctrl.act(B[i], int(q[i]), mem[i])
                while a >= A:  # the policy's own epsilon-moves take no time
                    mem[i] = ctrl.next_memory(mem[i], a, -1)
                    q[i] = P.epsilon_actions[a - A][1]
                    a = ctrl.act(B[i], int(q[i]), mem[i])
                acts[i] = a
        live = q >= 0
        if live.any() and not ctrl.epsilon_by_verifier:
            q[live] = [int(P.automaton_step(int(x), b[None, :])[0])
                       for x, b in zip(q[live], B[live], strict=True)]
        out = sim.step(s, acts, rng)
        total += g * out.reward
        g *= m.discount
        for a in np.unique(acts):
            sel = acts == a
            B[sel] = belief.update(m, B[sel], int(a), out.observation[sel])
        if ctrl.has_memory:
            mem = [ctrl.next_memory(x, int(a), int(o))
                   for x, a, o in zip(mem, acts, out.observation, strict=True)]
        s = out.state
    return float(total.mean()), float(total.std() / np.sqrt(runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=25.0)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    model = gridworld()
    P = product(model, translate(PAPER))
    t = time.perf_counter()
    res = learn(P, rng=np.random.default_rng(args.seed), max_seconds=args.seconds)
    learn_s = time.perf_counter() - t
    print(res.summary())
    for n in res.notes:
        print("  note:", n)
    rows = []
    for name, pol in (("heuristic", heuristic(model)), ("learned", res.policy)):
        ctrl = as_controller(pol, P)
        t = time.perf_counter()
        v = verify_montecarlo(P, ctrl, runs=args.runs, horizon=200,
                              rng=np.random.default_rng(1))
        mc_s = time.perf_counter() - t
        rew, se = discounted_reward(P, ctrl, args.runs, 150, np.random.default_rng(2))
        rows.append((name, v.value, v.lower, v.upper, mc_s, rew, se))
    print(f"\nlearning: {learn_s:.1f} s, estimate: satisfaction {res.satisfaction:.4f}, "
          f"value {res.value:.2f}")
    print(f"{'policy':10} {'MC sat':>7} {'99% CP interval':>19} {'MC s':>6} "
          f"{'reward':>8} {'+-se':>5}")
    for name, val, lo, hi, s_, rew, se in rows:
        print(f"{name:10} {val:7.4f} [{lo:.4f}, {hi:.4f}] {s_:6.1f} {rew:8.2f} {se:5.2f}")


if __name__ == "__main__":
    main()
