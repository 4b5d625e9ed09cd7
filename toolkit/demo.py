"""``iltl demo``: what the toolkit does today, on the built-in grid world.

It builds the model, writes it as a ``.pomdp`` file and reads it back, runs one seeded episode
with the Bayes filter tracking P(hazard) and P(goal), and then checks the filter against the
simulator on many runs at once: the mean belief of a region must match the fraction of runs
whose hidden state lies in it. The constraint pipeline (iLTL, LDBA, product, verification,
learner) joins the demo as it is built.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from toolkit import belief
from toolkit.cassandra import read_pomdp, write_pomdp
from toolkit.domains import gridworld
from toolkit.model import POMDP
from toolkit.simulate import Simulator

if TYPE_CHECKING:
    from automata.ldba import LDBA


def _policy(model: POMDP, B: np.ndarray, width: int, goal: tuple[int, int]) -> np.ndarray:
    """Head for the goal from the most likely cell: north first, then east (batched)."""
    cell = np.argmax(np.atleast_2d(B), axis=1)
    x, y = cell % width, cell // width
    act = np.where(y < goal[1], "north", np.where(x < goal[0], "east", "stay"))
    return np.array([model.action_index(str(a)) for a in act])


FORMULA = "F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"


def _automaton_part(model: POMDP, rng: np.random.Generator, steps: int,
                    output: Path | None) -> bool:
    """Translate the paper's example formula, draw it, and run it on a belief sequence."""
    from automata.draw import available_renderers, render
    from automata.labels import labeler
    from automata.ldba import check_ldba
    from automata.syntax import parse
    from automata.translator import translate

    phi = parse(FORMULA)
    auto = translate(phi)
    check_ldba(auto)
    print(f"5. formula  {phi}")
    print(f"   LDBA     {auto.n_states} states, {len(auto.epsilon_edges)} epsilon-jumps, "
          f"accepting {sorted(auto.accepting)} (the paper's figure)")
    if available_renderers():
        svg = (output.with_suffix(".svg") if output else Path(tempfile.gettempdir())
               / "iltl-demo-ldba.svg")
        render(auto, svg)
        print(f"   diagram  {svg}")
    lab = labeler(phi, model)
    sim = Simulator(model)
    s = int(sim.initial_states(1, rng)[0])
    b = model.p0.copy()
    beliefs = [b]
    for _ in range(steps):
        a = int(_policy(model, b, 4, (3, 3))[0])
        out = sim.step(s, a, rng)
        s = int(out.state[0])
        b = belief.update(model, b, a, int(out.observation[0]))
        beliefs.append(b)
    letters = [int(x) for x in lab.codes(np.array(beliefs))]
    aps = ", ".join(f"{i}: {ap}" for i, ap in enumerate(auto.aps))
    print(f"   labels L(b_t) of a new run, as bits over ({aps}): {letters}")
    # The LDBA waits in its initial state and must guess when to jump: find the earliest jump
    # after which a monitor survives the rest of this (finite) run.
    for _, t in auto.epsilon_edges:
        for start in range(len(letters)):
            if len(list(_run(auto, t, letters[start:]))) == len(letters) - start:
                print(f"   guessing epsilon to state {t} ({auto.state_name(t).rstrip(' ;')}) "
                      f"at t={start} keeps the run alive to the end")
                break
    return True


def _run(auto: LDBA, q: int | None, letters: list[int]) -> Iterator[int]:
    """The states of ``auto`` along ``letters`` from ``q``, until the rejecting sink."""
    for x in letters:
        if q is None:
            return
        q = auto.step(q, x)
        if q is None:
            return
        yield q


def run_demo(seed: int = 0, steps: int = 8, output: Path | None = None, runs: int = 20_000) -> int:
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    model = gridworld()
    width, goal = 4, (3, 3)
    hazard, goal_cells = list(model.region("hazard")), list(model.region("goal"))
    print("iltl demo: POMDP models, beliefs and simulation on the built-in grid world")
    print(f"  seed {seed}\n")
    print(f"1. model  {model}")
    print(f"   regions: hazard = {[model.states[i] for i in hazard]}, "
          f"goal = {[model.states[i] for i in goal_cells]}")

    with tempfile.TemporaryDirectory() as tmp:
        path = output or Path(tmp) / "gridworld.pomdp"
        write_pomdp(model, path)
        again = read_pomdp(path)
        same = again.allclose(model, atol=0.0)
        lines = path.read_text().count("\n")
        shown = path if output else "gridworld.pomdp"
        print(f"2. file   wrote {shown} ({lines} lines) and read it back: "
              f"{'identical' if same else 'DIFFERENT'}")

    sim = Simulator(model)
    s = int(sim.initial_states(1, rng)[0])
    b = model.p0.copy()
    print(f"3. one run of a go-to-goal policy on the belief, {steps} steps:")
    print(f"   {'t':>2}  {'action':<6} {'reading':<8} {'P(hazard)':>9} {'P(goal)':>8}  hidden")
    for t in range(steps):
        a = int(_policy(model, b, width, goal)[0])
        out = sim.step(s, a, rng)
        s, o = int(out.state[0]), int(out.observation[0])
        b = belief.update(model, b, a, o)
        print(f"   {t:>2}  {model.actions[a]:<6} {model.observations[o]:<8} "
              f"{b[hazard].sum():>9.4f} {b[goal_cells].sum():>8.4f}  {model.states[s]}")

    states = sim.initial_states(runs, rng)
    B = np.tile(model.p0, (runs, 1))
    for _ in range(steps):
        acts = _policy(model, B, width, goal)
        out = sim.step(states, acts, rng)
        for a in np.unique(acts):  # one batched update per action
            sel = acts == a
            B[sel] = belief.update(model, B[sel], int(a), out.observation[sel])
        states = out.state
    mean_goal = B[:, goal_cells].sum(axis=1).mean()
    frac_goal = np.isin(states, goal_cells).mean()
    mean_haz = B[:, hazard].sum(axis=1).mean()
    frac_haz = np.isin(states, hazard).mean()
    half = 3.0 * np.sqrt(0.25 / runs)
    ok = abs(mean_goal - frac_goal) < half and abs(mean_haz - frac_haz) < half
    print(f"4. filter check on {runs} batched runs after {steps} steps:")
    print(f"   mean P(goal)   {mean_goal:.4f}  vs runs in goal   {frac_goal:.4f}")
    print(f"   mean P(hazard) {mean_haz:.4f}  vs runs in hazard {frac_haz:.4f}")
    print(f"   {'agree' if ok else 'DISAGREE'} within 3 standard errors (+-{half:.4f})")
    ok = _automaton_part(model, rng, steps, output) and ok
    print("\nNot built yet: verification of policies and the learner (the paper's Algorithm 1);")
    print("the demo will run the whole pipeline as they land.")
    print(f"done in {time.perf_counter() - t0:.2f} s")
    return 0 if (same and ok) else 1
