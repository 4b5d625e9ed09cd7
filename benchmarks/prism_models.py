"""PRISM and DRN POMDPs read through stormpy: Storm's counts and Storm's belief-exploration
bounds beside the verified satisfaction of iltl's learned policy.

For each model: the states and observations of iltl's POMDP beside Storm's (they must be
equal), whether the property's labels are observable (each label a union of Storm's
observation classes: then a belief gives each label probability 0 or 1 after the first
step, so ``P(goal) > 0.5`` holds exactly when the state is labelled ``goal``), Storm's bounds
on ``Pmax=? [!"bad" U "goal"]`` -- the lower bound of its belief unfolding
(``stormpy.pomdp.verify_with_belief_unfolding``) and the upper bound of its belief
discretisation (``verify_with_belief_discretization``) -- and iltl's learned policy
(``verification.refine.learn_verified``, what ``iltl solve`` runs) for the iLTL formula
``!(P(bad) > 0.5) U (P(goal) > 0.5)`` with its verified satisfaction ``[lower, upper]``
(sound bounds of the exact verifier). A model without a ``bad`` label gets ``F "goal"``
and ``F (P(goal) > 0.5)``.

The policy's satisfaction is at most Pmax, so ``upper <= Storm's upper`` must hold (a lower
bound above Storm's sound upper bound would be a soundness bug); ``lower >= Storm's lower -
0.02`` is the acceptance margin of issue 14. Both are checked and printed.

    .venv/bin/python benchmarks/prism_models.py [--budget 20] [--seed 0] [--resolution 4]
        [--max-beliefs 20000]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from automata import parse
from automata.translator import translate
from toolkit.prism import StormModel, load_drn, load_prism
from toolkit.product import product
from verification.refine import learn_verified

#: A corridor 0..6 written here (a model with a constant and an infinite belief space): the
#: start is uniform over 1..5, ``bad`` (x = 0) and ``goal`` (x = 6) are seen, nothing else
#: is; each move slips the other way with probability ``slip``.
CORRIDOR = """\
pomdp
const double slip;
observables o endobservables
module corridor
  x : [0..6] init 3;
  o : [0..3] init 3; // 0: in the corridor, 1: bad, 2: goal, 3: before the start
  [] o=3 -> 1/5:(x'=1)&(o'=0) + 1/5:(x'=2)&(o'=0) + 1/5:(x'=3)&(o'=0)
          + 1/5:(x'=4)&(o'=0) + 1/5:(x'=5)&(o'=0);
  [left] o=0 -> (1-slip):(x'=x-1)&(o'=(x-1=0)?1:0) + slip:(x'=x+1)&(o'=(x+1=6)?2:0);
  [right] o=0 -> (1-slip):(x'=x+1)&(o'=(x+1=6)?2:0) + slip:(x'=x-1)&(o'=(x-1=0)?1:0);
  [stay] o=1 | o=2 -> true;
endmodule
label "goal" = o=2;
label "bad" = o=1;
"""


@dataclass
class Row:
    """One line of the table."""

    model: str
    states: str
    observations: str
    labels: str
    storm_property: str
    storm: tuple[float, float] | None = None
    storm_seconds: float = 0.0
    formula: str = ""
    iltl: tuple[float, float] | None = None
    iltl_seconds: float = 0.0
    stopped: str = ""


def examples() -> list[tuple[str, Path, dict[str, str]]]:
    """The POMDPs shipped with stormpy, and the corridor (written to a temporary folder)."""
    from stormpy.examples import files

    folder = Path(files.prism_pomdp_maze).parent
    corridor = Path(tempfile.mkdtemp(prefix="iltl-prism-")) / "corridor.prism"
    corridor.write_text(CORRIDOR, encoding="utf-8")
    return [("maze_2.prism", folder / "maze_2.prism", {}),
            ("3x3grid.prism", folder / "3x3grid.prism", {}),
            ("maze-concise.prism", folder / "maze-concise.prism", {}),
            ("maze.drn", folder / "maze.drn", {}),
            ("corridor.prism slip=0.2", corridor, {"slip": "0.2"})]


def storm_model(path: Path, constants: dict[str, str]) -> Any:
    """The model as Storm builds it, independently of :mod:`toolkit.prism`."""
    import stormpy
    import stormpy.io

    if path.suffix == ".drn":
        options = stormpy.io.DirectEncodingParserOptions()
        options.build_choice_labeling = True  # Storm's belief exploration needs them
        return stormpy.build_model_from_drn(str(path), options=options)
    program = stormpy.parse_prism_program(str(path))
    if constants:
        program, _ = stormpy.instantiate_constants(
            program, ",".join(f"{k}={v}" for k, v in constants.items()))
    options = stormpy.BuilderOptions(build_full=True)
    return stormpy.build_model(program, options=options)


def observable(built: Any, label: str) -> bool:
    """Whether ``label`` is a union of Storm's observation classes."""
    obs = np.asarray(list(built.observations))
    marked = np.zeros(obs.size, dtype=bool)
    marked[[int(s) for s in built.labeling.get_states(label)]] = True
    return all(len(set(marked[obs == o].tolist())) <= 1 for o in np.unique(obs))


def storm_bounds(built: Any, prop: str, resolution: int,
                 max_beliefs: int) -> tuple[tuple[float, float], float]:
    """Storm's lower (belief unfolding) and upper (belief discretisation) bounds on
    ``prop``, and the seconds both took."""
    import stormpy
    import stormpy.pomdp

    formula = stormpy.parse_properties(prop)[0]
    t0 = time.perf_counter()
    lo = stormpy.pomdp.verify_with_belief_unfolding(built, formula,
                                                    max_exploration_size=max_beliefs)
    hi = stormpy.pomdp.verify_with_belief_discretization(built, formula, resolution)
    return (float(lo.value), float(hi.value)), time.perf_counter() - t0


def iltl_bounds(model: Any, formula: str, budget: float,
                seed: int) -> tuple[tuple[float, float], float, str]:
    """iltl's learned policy's verified satisfaction ``(lower, upper)``, seconds, stop."""
    t0 = time.perf_counter()
    P = product(model, translate(parse(formula)))
    res = learn_verified(P, rng=np.random.default_rng(seed), max_seconds=budget)
    return (res.lower, res.upper), time.perf_counter() - t0, res.stopped


def measure(name: str, path: Path, constants: dict[str, str], args: argparse.Namespace) -> Row:
    """The row of one model."""
    read: StormModel = (load_drn(path) if path.suffix == ".drn"
                        else load_prism(path, constants))
    m = read.pomdp
    built = storm_model(path, constants)
    row = Row(name, f"{m.n_states}/{built.nr_states}",
              f"{m.n_observations}/{built.nr_observations}", "", "")
    labels = [x for x in ("bad", "goal") if x in m.regions]
    row.labels = ", ".join(f"{x} ({'observable' if observable(built, x) else 'hidden'})"
                           for x in labels) or "none"
    if "goal" not in labels:
        return row
    if "bad" in labels:
        row.storm_property = 'Pmax=? [!"bad" U "goal"]'
        row.formula = "!(P(bad) > 0.5) U (P(goal) > 0.5)"
    else:
        row.storm_property = 'Pmax=? [F "goal"]'
        row.formula = "F (P(goal) > 0.5)"
    row.storm, row.storm_seconds = storm_bounds(built, row.storm_property, args.resolution,
                                                args.max_beliefs)
    row.iltl, row.iltl_seconds, row.stopped = iltl_bounds(m, row.formula, args.budget,
                                                          args.seed)
    return row


def verdict(row: Row, margin: float = 0.02, tol: float = 1e-9) -> str:
    """``ok``, or what fails: the lower bound more than ``margin`` below Storm's, or an
    upper bound above Storm's sound upper bound (a soundness bug)."""
    if row.storm is None or row.iltl is None:
        return "-"
    problems = []
    if row.iltl[1] > row.storm[1] + tol:
        problems.append("UPPER ABOVE STORM'S UPPER")
    if row.iltl[0] > row.storm[1] + tol:
        problems.append("LOWER ABOVE STORM'S UPPER (soundness)")
    gap = row.storm[0] - row.iltl[0]
    if gap > margin:
        problems.append(f"lower {gap:.4f} below Storm's")
    elif gap > tol:
        problems.append(f"ok (lower {gap:.4f} below Storm's)")
    return "; ".join(problems) or "ok"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=20.0,
                    help="seconds of learn-verify-refine per model (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resolution", type=int, default=4,
                    help="Storm's belief discretisation resolution (default 4)")
    ap.add_argument("--max-beliefs", type=int, default=20_000,
                    help="Storm's belief unfolding size limit (default 20000)")
    args = ap.parse_args()
    header = ("model", "states iltl/Storm", "obs iltl/Storm", "labels", "Storm property",
              "Storm [lo, hi]", "s", "iLTL formula", "iltl verified [lower, upper]", "s",
              "verdict")
    rows = []
    for name, path, constants in examples():
        r = measure(name, path, constants, args)
        rows.append((r.model, r.states, r.observations, r.labels, r.storm_property or "-",
                     "-" if r.storm is None else f"[{r.storm[0]:.6f}, {r.storm[1]:.6f}]",
                     f"{r.storm_seconds:.2f}", r.formula or "-",
                     "-" if r.iltl is None else f"[{r.iltl[0]:.6f}, {r.iltl[1]:.6f}]",
                     f"{r.iltl_seconds:.1f}", verdict(r)))
    widths = [max(len(str(x[i])) for x in (header, *rows)) for i in range(len(header))]
    for line in (header, *rows):
        print(" | ".join(str(x).ljust(w) for x, w in zip(line, widths, strict=True)))
    print(f"\nbudget {args.budget:g} s per model, seed {args.seed}, Storm resolution "
          f"{args.resolution}, max beliefs {args.max_beliefs}; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
