"""The ``iltl`` command.

Heavy modules (numpy, scipy, sympy, cvxpy, networkx) are imported inside the commands, so that
``iltl --help`` starts fast. Errors caused by the user's input print one line,
``iltl: error: ...``, and exit with status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toolkit.model import POMDP

EXIT_USAGE = 2
#: Exit status when standard output is closed early (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141


class _Parser(argparse.ArgumentParser):
    """argparse, with its usage errors in the same one-line form as ours."""

    def error(self, message: str) -> Any:
        self.exit(EXIT_USAGE, f"iltl: error: {message} (see '{self.prog} --help')\n")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="seed of the random generator (default 0)")


def _model_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "model",
        metavar="MODEL",
        help="a .pomdp file, a PRISM model (.prism, .pm, .nm) or a Storm .drn file (read "
        "through stormpy), or a built-in domain: tiger, gridworld, gridworld-exits, tag, "
        "rocksample (rocksample:N,K for other sizes)",
    )
    p.add_argument(
        "--renormalize",
        action="store_true",
        help="divide rows of T, O and start by their sums (for files with rounded numbers)",
    )
    _const_arg(p)
    p.add_argument(
        "--reward", metavar="NAME", default=None,
        help="PRISM and DRN models: the reward structure to read (default: the only one, "
        "if there is one; --reward '' is PRISM's unnamed one)",
    )
    p.add_argument(
        "--discount", type=float, default=None, metavar="GAMMA",
        help="the model's discount, in (0, 1] (default: the file's; 0.95 for PRISM and DRN "
        "models, which have none)",
    )


def _const_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--const", action="append", default=[], metavar="NAME=VALUE",
        help="PRISM models: the value of an undefined constant, e.g. --const N=3; repeatable, "
        "or comma-separated as in Storm's --constants: --const N=3,p=0.5",
    )


def _ap_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ap", action="append", default=[], metavar="NAME=RELATION",
        help="define the abstract proposition NAME as a relation, e.g. safe='P(hazard) < 0.1'",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="iltl",
        description="Control of POMDPs under iLTL constraints: LTL over beliefs whose atomic "
        "propositions are functions of the belief, f(b) > 0.",
        epilog="Run 'iltl COMMAND --help' for the options of a command.",
    )
    from toolkit import __version__

    parser.add_argument("--version", action="version", version=f"iltl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, texts, add_arguments, run in _commands():
        p = sub.add_parser(name, help=texts["help"], description=texts.get("description"))
        add_arguments(p)
        p.set_defaults(run=run)
    return parser


def _commands() -> tuple[tuple[str, dict[str, str], Callable[[argparse.ArgumentParser], None],
                               Callable[[argparse.Namespace], int]], ...]:
    """The subcommands in the order of ``iltl --help``: name, the help (and description) of
    its parser, the function that adds its arguments and the one that runs it."""
    return (
        ("demo", {"help": "run the pipeline on the built-in grid world and explain it"},
         _demo_arguments, _cmd_demo),
        ("info", {"help": "load a model, validate it and summarise it"},
         _info_arguments, _cmd_info),
        ("simulate", {"help": "simulate runs of a model under a simple policy"},
         _simulate_arguments, _cmd_simulate),
        ("translate", {
            "help": "translate an iLTL formula to an LDBA (HOA on standard output by default)",
            "description": "Translate an iLTL formula, or a file of them (-F, one a line), to "
            "limit-deterministic Büchi automata, or tabulate their sizes (--stats).",
        }, _translate_arguments, _cmd_translate),
        ("render", {"help": "draw an automaton (from a formula or a .hoa file)"},
         _render_arguments, _cmd_render),
        ("verify", {
            "help": "the probability that a policy satisfies an iLTL formula (exact, Monte Carlo)",
            "description": "Verify a policy against an iLTL constraint: the probability that "
            "the belief sequence satisfies the formula (the Büchi condition on the product).",
        }, _verify_arguments, _cmd_verify),
        ("solve", {
            "help": "learn a policy maximising reward under an iLTL constraint (Algorithm 1)",
            "description": "Learn a policy for MODEL that maximises the probability of "
            "satisfying the formula first and discounted reward second (the paper's Algorithm "
            "1, with the corrections of docs/corrections.md).",
        }, _solve_arguments, _cmd_solve),
        ("run", {
            "help": "run a saved policy on a model and print the trajectory",
            "description": "Run a policy on the simulator, tracking the belief b and the LDBA "
            "state q, and print one row per step and one per epsilon-move (* marks accepting "
            "q). A policy from 'iltl solve' plays its own epsilon-moves; other policies take an "
            "epsilon-move as soon as one is enabled (the rule 'first').",
        }, _run_arguments, _cmd_run),
        ("domain", {"help": "write a built-in domain as a .pomdp file"},
         _domain_arguments, _cmd_domain),
    )


def _demo_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--budget", type=float, default=20.0,
                   help="learning time in seconds (default 20)")
    p.add_argument("--runs", type=int, default=2000,
                   help="Monte Carlo runs per policy (default 2000)")
    p.add_argument("-o", "--output", type=Path,
                   help="a folder to keep the model, the LDBA diagram and the policy in")


def _info_arguments(p: argparse.ArgumentParser) -> None:
    _model_arg(p)
    _common(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _simulate_arguments(p: argparse.ArgumentParser) -> None:
    _model_arg(p)
    _common(p)
    p.add_argument("--steps", type=int, default=10, help="steps per run (default 10)")
    p.add_argument("--runs", type=int, default=1, help="number of runs (default 1)")
    p.add_argument(
        "--action",
        help="always take this action (name or index); default: uniformly random actions",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


#: Output formats of ``iltl translate``.
_FORMATS = ("hoa", "dot", "svg", "png", "pdf", "tikz", "json", "text")


def _positive(kind: type, what: str) -> Callable[[str], float]:
    """An argparse ``type``: a positive ``kind`` (int or float; floats may be ``inf``, no
    limit); anything else is a one-line usage error."""

    def convert(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a positive {what}, got {text!r}") from None
        if not value > 0:  # also refuses nan
            raise argparse.ArgumentTypeError(f"expected a positive {what}, got {text!r}")
        return value

    return convert


def _translate_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("formula", metavar="FORMULA", nargs="?",
                   help="e.g. 'F G (P(hazard) < 0.1)', or a .hoa file (give FORMULA or -F)")
    p.add_argument("-F", "--file", action="append", default=[], dest="files", metavar="FILE",
                   help="translate the formulas of FILE, one a line ('-': standard input; "
                        "blank lines and lines starting with # are skipped); repeatable")
    p.add_argument("--stats", nargs="?", const="csv", choices=("csv", "json"), default=None,
                   help="print a table, one row per formula (states, edges, jumps, accepting "
                        "states, propositions, deterministic, seconds, status) instead of "
                        "the automata (bare --stats: csv)")
    p.add_argument("--format", choices=list(_FORMATS), default=None,
                   help="output format (default: from the -o suffix, else hoa)")
    p.add_argument("-o", "--output", type=Path, help="write here instead of standard output")
    _ap_args(p)
    p.add_argument("--model", help="a model (file or built-in domain) for --simplex")
    _const_arg(p)
    p.add_argument("--simplex", action="store_true",
                   help="drop letters no belief of --model can produce (linear relations: LP)")
    p.add_argument("--state-limit", type=_positive(int, "integer"), default=None, metavar="N",
                   help="stop with an error beyond this many states (default 20000)")
    p.add_argument("--time-limit", type=_positive(float, "number of seconds"), default=600.0,
                   metavar="SECONDS",
                   help="stop a translation after this many seconds (per formula; default "
                        "600; inf: no limit)")
    p.add_argument("--memory-limit", type=_positive(float, "number of megabytes"),
                   default=8000.0, metavar="MB",
                   help="stop a translation whose memory grows by more than this many MB "
                        "(per formula; default 8000; inf: no limit)")
    p.add_argument("--bdd", choices=("cudd", "python"), default=None,
                   help="the BDD package (default: cudd where it imports, else python; the "
                        "environment variable ILTL_BDD also picks one)")
    _common(p)


def _render_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", metavar="FORMULA|FILE.hoa|FILE.gv",
                   help="an iLTL formula, an automaton in HOA, or Graphviz DOT text (.gv, .dot: "
                        "laid out as it is, e.g. a belief graph from iltl verify --graph)")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="the picture: .svg, .png, .pdf, .dot or .tex (TikZ)")
    _ap_args(p)
    p.add_argument("--timeout", type=float, default=10.0, help="layout time limit in seconds")
    _common(p)


def _verify_arguments(p: argparse.ArgumentParser) -> None:
    _model_arg(p)
    p.add_argument("--policy", required=True, metavar="P",
                   help="a learned policy (.json from 'iltl solve'), a SARSOP .policy file, a "
                   "finite-state controller (.json), or action:NAME (always that action)")
    p.add_argument("--formula", required=True, metavar="F", help="the iLTL constraint")
    _ap_args(p)
    p.add_argument("--method", choices=["exact", "montecarlo", "both"], default="both")
    p.add_argument("--epsilon", choices=["optimal", "never", "first"], default="optimal",
                   help="how epsilon-moves are resolved for policies that do not choose them "
                   "(default optimal: P(the belief sequence satisfies F))")
    _exact_arguments(p.add_argument_group("exact analysis"))
    _montecarlo_arguments(p.add_argument_group("Monte Carlo"))
    p.add_argument("--json", action="store_true", help="print one JSON object per method")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _common(p)


def _exact_arguments(g: argparse._ArgumentGroup) -> None:
    g.add_argument("--tolerance", type=float, default=1e-15,
                   help="beliefs with the same label, equal up to this relative tolerance on "
                   "the same support, are merged (default 1e-15: a few units in the last "
                   "place; 0 merges only identical beliefs)")
    g.add_argument("--max-nodes", type=int, default=200_000, help="node budget (default 200000)")
    g.add_argument("--max-depth", type=int, default=None, help="depth budget (default none)")
    g.add_argument("--max-seconds", type=float, default=None, help="time budget (default none)")
    g.add_argument("--order", choices=["breadth", "probability"], default="probability",
                   help="expand the most probable pending beliefs first (default: tighter "
                   "bounds on the same budget) or those found first (breadth)")
    g.add_argument("--no-max", action="store_true",
                   help="skip the maximum over all policies on the explored belief MDP")
    g.add_argument("--graph", type=Path, default=None,
                   help="export the explored graph (.dot, .graphml, .svg, .png or .pdf)")
    g.add_argument("--storm-chain", type=Path, default=None, metavar="FILE.drn",
                   help="export the Markov chain the policy induces on the explored graph as "
                   "Storm DRN (frontier rejecting; FILE.upper.drn: frontier accepting), for "
                   "storm --explicit-drn FILE.drn --prop 'P=? [G F \"acc\"]'")
    g.add_argument("--storm-chain-kind", choices=["belief", "state"], default="belief",
                   help="one DRN state per belief node, or per (model state, belief node) "
                   "with the model's own probabilities (default belief)")
    g.add_argument("--fsc-json", type=Path, default=None,
                   help="write the finite-state controller being verified as JSON")
    g.add_argument("--fsc-layout", choices=["iltl", "storm"], default="iltl",
                   help="the JSON layout of --fsc-json (default iltl)")


def _montecarlo_arguments(g: argparse._ArgumentGroup) -> None:
    g.add_argument("--runs", type=int, default=None,
                   help="number of runs (default: from --precision and --confidence)")
    g.add_argument("--precision", type=float, default=0.01,
                   help="half-width for the sample size (Okamoto bound; default 0.01)")
    g.add_argument("--confidence", type=float, default=0.99, help="default 0.99")
    g.add_argument("--horizon", type=int, default=None, help="steps per run")
    g.add_argument("--window", type=int, default=None,
                   help="accepting if an accepting state was seen in the last K steps")
    g.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")


def _solve_arguments(p: argparse.ArgumentParser) -> None:
    _model_arg(p)
    p.add_argument("--formula", default="true", metavar="F",
                   help="the iLTL constraint (default: true, an unconstrained POMDP)")
    _ap_args(p)
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--model-based", dest="mode", action="store_const", const="model-based",
                      help="exact-expectation backups with the model (default)")
    mode.add_argument("--sample-based", dest="mode", action="store_const",
                      const="sample-based", help="backups from sampled observations only")
    p.set_defaults(mode="model-based")
    p.add_argument("--qp", choices=["auto", "exact", "two-discount"], default="auto",
                   help="how the satisfaction value Q_p is computed: exact analysis of the "
                   "sampled belief graph, the two-discount scheme, or auto (two-discount while "
                   "the graph is open, exact once it is closed; the default)")
    p.add_argument("--estimate-model", action="store_true",
                   help="filter beliefs with a model estimated from simulator data")
    p.add_argument("--budget", type=float, default=60.0, metavar="SECONDS",
                   help="time budget in seconds (default 60); with --refine it covers the "
                   "learning and the exact verification rounds")
    p.add_argument("--refine", action=argparse.BooleanOptionalAction, default=True,
                   help="learn-verify-refine (the default): verify the policy exactly while "
                   "learning, print the verified lower bound beside the learner's estimate "
                   "each round, add the verifier's counterexamples to the learner's graph, "
                   "and stop early when the two meet; --no-refine: learn for the budget, then "
                   "verify once")
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="the policy file (.json, with an .npz beside it)")
    p.add_argument("--sarsop", type=Path, default=None,
                   help="also write a SARSOP .policy file (formula true only)")
    g = p.add_argument_group(
        "verification of the returned policy",
        "the satisfaction printed is the returned policy's, as the verifiers show it: sound "
        "bounds by exact analysis, an estimate by Monte Carlo; the learner's own graph "
        "optimum is printed under its own name")
    g.add_argument("--verify-seconds", type=float, default=None, metavar="SECONDS",
                   help="with --no-refine: time for verifying the policy (default: half the "
                   "budget, 5 to 60 s); the refine loop verifies within --budget")
    g.add_argument("--verify-runs", type=int, default=1000, metavar="N",
                   help="Monte Carlo runs for the satisfaction and reward estimates "
                   "(default 1000; 0: exact bounds only)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--quiet", action="store_true", help="no progress bar or log lines")
    _common(p)


def _run_arguments(p: argparse.ArgumentParser) -> None:
    _model_arg(p)
    p.add_argument("--policy", required=True, metavar="P",
                   help="a policy from 'iltl solve' (.json), a SARSOP .policy file, a "
                   "finite-state controller (.json), or action:NAME")
    p.add_argument("--formula", default=None, metavar="F",
                   help="the constraint to track (default: the one saved with the policy)")
    _ap_args(p)
    p.add_argument("--steps", type=int, default=20, help="steps to run (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _common(p)


def _domain_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "name", metavar="NAME",
        help="tiger, gridworld, gridworld-exits, tag, rocksample or rocksample:N,K"
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="the .pomdp file to write")
    _common(p)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    from toolkit.errors import IltlError

    try:
        run: Callable[[argparse.Namespace], int] = args.run
        return run(args)
    except IltlError as e:
        print(f"iltl: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("iltl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (iltl info m | head): stop quietly, as Unix tools do, and keep
        # Python from complaining again when it flushes standard output at exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


# -- commands ------------------------------------------------------------------------------------


def load_model(spec: str, renormalize: bool = False,
               constants: Sequence[str] | Mapping[str, str] = (), reward: str | None = None,
               discount: float | None = None) -> POMDP:
    """A model from a file path, or from a built-in domain name (``rocksample:7,8``).

    ``.prism``, ``.pm`` and ``.nm`` files are PRISM models and ``.drn`` files Storm's DRN
    format, read through stormpy (:mod:`toolkit.prism`); other files are ``.pomdp`` files.
    ``constants`` are ``--const NAME=VALUE`` options or a mapping of names to values (PRISM
    only), ``reward`` names a reward structure (PRISM and DRN), ``discount`` replaces the
    model's discount.
    """
    return load_model_details(spec, renormalize, constants, reward, discount)[0]


def load_model_details(spec: str, renormalize: bool = False,
                       constants: Sequence[str] | Mapping[str, str] = (),
                       reward: str | None = None, discount: float | None = None,
                       ) -> tuple[POMDP, dict[str, Any]]:
    """:func:`load_model`, with what ``iltl info`` adds for PRISM and DRN models (Storm's
    counts, the reward structure read, notes; empty for other models)."""
    from toolkit.errors import IltlError

    if discount is not None and not 0 < discount <= 1:
        raise IltlError(f"--discount must lie in (0, 1], got {discount}")
    path = Path(spec)
    from toolkit.prism import DRN_SUFFIXES, PRISM_SUFFIXES, is_storm_file

    storm = is_storm_file(path)
    if constants and path.suffix.lower() not in PRISM_SUFFIXES:
        raise IltlError(f"--const is for PRISM models ({', '.join(PRISM_SUFFIXES)}), not "
                        f"{spec}")
    if reward is not None and not storm:
        raise IltlError(f"--reward is for PRISM and DRN models, not {spec}")
    if storm:
        from toolkit.prism import DEFAULT_DISCOUNT, load_drn, load_prism, parse_constants

        gamma = DEFAULT_DISCOUNT if discount is None else discount
        if path.suffix.lower() in DRN_SUFFIXES:
            read = load_drn(path, reward, discount=gamma, renormalize=renormalize)
        else:
            defined = (dict(constants) if isinstance(constants, Mapping)
                       else parse_constants(constants))
            read = load_prism(path, defined, reward, discount=gamma, renormalize=renormalize)
        return read.pomdp, read.summary()
    model = _load_plain(spec, renormalize)
    if discount is not None:
        model = dataclasses.replace(model, discount=discount)
    return model, {}


def _load_plain(spec: str, renormalize: bool) -> POMDP:
    """A ``.pomdp`` file or a built-in domain."""
    from toolkit.errors import IltlError

    path = Path(spec)
    if path.exists():
        from toolkit.cassandra import read_pomdp

        return read_pomdp(path, renormalize=renormalize)
    from toolkit.domains import DOMAINS

    name, _, params = spec.partition(":")
    if name not in DOMAINS:
        known = ", ".join(sorted(DOMAINS))
        raise IltlError(f"{spec}: no such file, and not a built-in domain ({known})")
    args: list[int] = []
    if params:
        try:
            args = [int(x) for x in params.split(",")]
        except ValueError:
            raise IltlError(
                f"{spec}: domain parameters must be integers, as in rocksample:7,8"
            ) from None
    return DOMAINS[name](*args)


def _summary(model: POMDP) -> dict[str, Any]:
    return {
        "name": model.name,
        "states": model.n_states,
        "actions": model.n_actions,
        "observations": model.n_observations,
        "discount": model.discount,
        "storage": "sparse" if model.is_sparse else "dense",
        "transitions_nonzero": model.nnz,
        "regions": {k: [model.states[i] for i in v] for k, v in model.regions.items()},
    }


def _model_from_args(args: argparse.Namespace) -> POMDP:
    """The model of a command's MODEL argument and its options (``--renormalize``,
    ``--const``, ``--reward``, ``--discount``)."""
    return load_model(args.model, args.renormalize, args.const, args.reward, args.discount)


def _cmd_info(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    model, details = load_model_details(args.model, args.renormalize, args.const, args.reward,
                                        args.discount)
    info: dict[str, Any] = {**_summary(model), **details,
                            "load_seconds": round(time.perf_counter() - t0, 4)}
    if args.json:
        print(json.dumps(info))
        return 0
    width = max(len(k) for k in info)
    for k, v in info.items():
        if k == "regions":
            v = "; ".join(f"{r}: {' '.join(m)}" for r, m in v.items()) or "none"
        elif k == "storm":
            v = (f"{v['type']}, {v['states']} states, {v['choices']} choices, "
                 f"{v['observations']} observations")
        elif k == "constants":
            v = ", ".join(f"{c}={x}" for c, x in v.items()) or "none"
        elif k in ("reward_model", "reward_models") or (k == "notes" and not v):
            continue
        elif k == "notes":
            v = "; ".join(v)
        print(f"{k.replace('_', ' '):<{width}}  {v}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import IltlError
    from toolkit.simulate import rollout

    if args.steps < 0 or args.runs < 1:
        raise IltlError("--steps must be >= 0 and --runs >= 1")
    model = _model_from_args(args)
    rng = np.random.default_rng(args.seed)
    if args.action is None:

        def policy(b: np.ndarray) -> int:
            return int(rng.integers(model.n_actions))
    else:
        fixed = model.action_index(int(args.action) if args.action.isdigit() else args.action)

        def policy(b: np.ndarray) -> int:
            return fixed

    runs = [rollout(model, policy, args.steps, rng) for _ in range(args.runs)]
    returns = [r.discounted_return(model.discount) for r in runs]
    if args.json:
        out = {
            "model": model.name,
            "seed": args.seed,
            "runs": args.runs,
            "steps": args.steps,
            "discounted_returns": returns,
            "mean_discounted_return": float(np.mean(returns)),
        }
        print(json.dumps(out))
        return 0
    if args.runs == 1:
        _print_trajectory(model, runs[0])
    print(f"mean discounted return over {args.runs} run(s): {np.mean(returns):.6g}")
    return 0


def _print_trajectory(model: POMDP, traj: Any) -> None:
    import numpy as np

    print(f"{'t':>3}  {'action':<12} {'observation':<14} {'reward':>8}  most likely state (belief)")
    for t in range(traj.actions.size):
        b = traj.beliefs[t + 1]
        top = int(np.argmax(b))
        print(
            f"{t:>3}  {model.actions[traj.actions[t]]:<12} "
            f"{model.observations[traj.observations[t]]:<14} {traj.rewards[t]:>8.3g}  "
            f"{model.states[top]} ({b[top]:.3f})"
        )


def _syntax_error(e: Any, where: str, first_line: int = 1) -> Exception:
    """A :class:`FormulaSyntaxError` of text that starts at line ``first_line`` of ``where``,
    as a one-line ``WHERE:LINE:COLUMN: REASON`` error (raise it ``from e``: the class of
    ``__cause__`` names the error in ``--stats`` rows)."""
    from toolkit.errors import ParseError

    return ParseError(e.reason, file=where, line=first_line + e.line - 1, column=e.column)


def _ap_specs(aps: Sequence[str]) -> list[tuple[str, str]]:
    """``--ap NAME=RELATION`` options as ``(name, relation text)`` pairs."""
    from toolkit.errors import IltlError

    specs = []
    for spec in aps:
        name, eq, rel = spec.partition("=")
        name = name.strip()
        if not eq or not name:
            raise IltlError(f"--ap {spec!r}: expected NAME=RELATION")
        specs.append((name, rel))
    return specs


def _parse_relation(name: str, rel: str) -> Any:
    from automata.syntax import FormulaSyntaxError, parse

    try:
        return parse(rel)
    except FormulaSyntaxError as e:
        raise _syntax_error(e, f"--ap {name}") from e


def _prop_names(phi: Any) -> set[str]:
    from automata.formula import Prop, atoms

    return {a.name for a in atoms(phi) if isinstance(a, Prop)}


def parse_formula(text: str, aps: Sequence[str] = (), where: str = "formula") -> Any:
    """Parse a formula and apply ``--ap NAME=RELATION`` definitions; one-line errors."""
    from automata import substitute
    from automata.syntax import FormulaSyntaxError, parse
    from toolkit.errors import IltlError

    try:
        phi = parse(text)
    except FormulaSyntaxError as e:
        raise _syntax_error(e, where) from e
    mapping: dict[Any, object] = {}
    names = _prop_names(phi)
    for name, rel in _ap_specs(aps):
        if name not in names:
            known = ", ".join(sorted(names)) or "none"
            raise IltlError(f"--ap {name}: the formula has no proposition {name!r} "
                            f"(its abstract propositions: {known})")
        mapping[name] = _parse_relation(name, rel)
    return substitute(phi, mapping) if mapping else phi


def _translate_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`automata.translator.translate` that ``args`` sets
    (``iltl render`` has none of the budget options: no budget there)."""
    from automata.translator import DEFAULT_STATE_LIMIT

    def budget(name: str) -> float | None:
        value = getattr(args, name, None)
        return None if value is None or value == float("inf") else value

    return {
        "state_limit": getattr(args, "state_limit", None) or DEFAULT_STATE_LIMIT,
        "max_seconds": budget("time_limit"),
        "max_memory_mb": budget("memory_limit"),
        "backend": getattr(args, "bdd", None),
    }


def _automaton(args: argparse.Namespace, source: str) -> Any:
    from automata.translator import translate

    path = Path(source)
    if path.suffix.lower() == ".hoa" and path.exists():
        from automata.hoa import from_hoa
        from toolkit.fileio import read_utf8

        text = read_utf8(path, "HOA")
        return from_hoa(text, file=str(path))
    phi = parse_formula(source, args.ap)
    return translate(phi, **_translate_options(args))


def _output_format(args: argparse.Namespace) -> str:
    from toolkit.errors import IltlError

    fmt: str | None = args.format
    if fmt is None:
        suffix = args.output.suffix.lower().lstrip(".") if args.output else ""
        fmt = {"tex": "tikz", "gv": "dot", "txt": "text"}.get(suffix, suffix) or "hoa"
        if fmt not in _FORMATS:
            raise IltlError(f"{args.output}: unknown output suffix; pass --format")
    return fmt


def _write_output(args: argparse.Namespace, data: bytes) -> None:
    from toolkit.fileio import atomic_write_bytes

    if args.output is None:
        sys.stdout.write(data.decode("utf-8"))
        sys.stdout.flush()
    else:
        atomic_write_bytes(args.output, data)


def _automaton_text(auto: Any, fmt: str) -> str:
    return {
        "hoa": auto.to_hoa,
        "dot": auto.to_dot,
        "tikz": auto.to_tikz,
        "json": lambda: json.dumps(auto.to_dict(), indent=1),
        "text": auto.to_text,
    }[fmt]().rstrip("\n")


def _check_backend(backend: str | None) -> None:
    """Refuse an unusable ``--bdd`` (or ``ILTL_BDD``) once, before any translation."""
    from automata.bdd import new_manager

    new_manager(0, backend)


def _cmd_translate(args: argparse.Namespace) -> int:
    from toolkit.errors import IltlError

    if args.files and args.formula is not None:
        raise IltlError("give a FORMULA or -F FILE, not both")
    if not args.files and args.formula is None:
        raise IltlError("give a FORMULA, or -F FILE for a file of formulas (one a line)")
    if args.simplex and not args.model:
        raise IltlError("--simplex needs --model MODEL (the simplex is over its states)")
    if args.stats and args.format:
        raise IltlError("--stats writes a table, not automata: drop --format")
    _ap_specs(args.ap)
    if args.files or args.stats:
        return _translate_batch(args)
    _check_backend(args.bdd)
    fmt = _output_format(args)
    if fmt in ("png", "pdf") and args.output is None:
        raise IltlError(f"--format {fmt} is binary: pass -o FILE")
    auto = _automaton(args, args.formula)
    if args.simplex:
        auto = _simplex(auto, load_model(args.model, constants=args.const), "")
    if fmt in ("svg", "png", "pdf"):
        from automata.draw import render_bytes

        data = render_bytes(auto, fmt)
    else:
        data = (_automaton_text(auto, fmt) + "\n").encode("utf-8")
    _write_output(args, data)
    return 0


def _simplex(auto: Any, model: POMDP, where: str) -> Any:
    from automata.simplex import restrict_to_simplex

    auto, report = restrict_to_simplex(auto, model)
    print(f"simplex: {where}removed {report.cubes_removed} of {report.cubes_checked} letter "
          f"cubes, {report.edges_removed} edges; {report.states_before} -> "
          f"{report.states_after} states", file=sys.stderr)
    return auto


# -- iltl translate -F FILE, --stats ---------------------------------------------------------------

#: The columns of ``iltl translate --stats``, in order.
STATS_COLUMNS = ("file", "line", "formula", "states", "edges", "epsilon", "accepting", "aps",
                 "deterministic", "seconds", "status")

_STDIN = "<stdin>"


@dataclasses.dataclass
class _Row:
    """One formula of a batch: where it comes from, then what its translation gave."""

    file: str
    line: int
    formula: str  #: the line, stripped
    source: str  #: the line as it is (syntax errors point at its columns)
    phi: Any = None  #: the formula, once parsed and with the --ap definitions applied
    hoa: bool = False  #: the source is a .hoa file (the FORMULA argument only)
    auto: Any = None
    seconds: float | None = None
    status: str = "ok"

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"

    def fail(self, e: BaseException) -> None:
        """Record error ``e``: its class (the syntax error's for a wrapped one) and the first
        line of its message."""
        from automata.syntax import FormulaSyntaxError

        cause = e.__cause__
        named = cause if isinstance(cause, FormulaSyntaxError | MemoryError) else e
        message = (str(e).strip().splitlines() or [""])[0]
        self.status = f"{type(named).__name__}: {message}"

    def stats(self) -> dict[str, Any]:
        a = self.auto
        counts: dict[str, Any] = dict.fromkeys(STATS_COLUMNS[3:9])
        if a is not None:
            counts = {
                "states": a.n_states,
                "edges": sum(len(es) for es in a.edges),
                "epsilon": sum(len(ts) for ts in a.epsilon),
                "accepting": len(a.accepting),
                "aps": a.n_aps,
                "deterministic": a.is_deterministic,
            }
        seconds = None if self.seconds is None else round(self.seconds, 4)
        return {"file": self.file, "line": self.line, "formula": self.formula, **counts,
                "seconds": seconds, "status": self.status}


def _read_source(spec: str) -> tuple[str, str]:
    """``(name, text)`` of a ``-F`` argument: a file, or ``-`` for standard input."""
    from toolkit.errors import IltlError

    name = _STDIN if spec == "-" else spec
    try:
        if spec == "-":
            stream = getattr(sys.stdin, "buffer", None)
            raw: bytes | str = stream.read() if stream is not None else sys.stdin.read()
        else:
            raw = Path(spec).read_bytes()
    except OSError as e:
        raise IltlError(f"{name}: cannot read: {e.strerror or e}") from None
    if isinstance(raw, str):
        return name, raw
    try:
        return name, raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise IltlError(f"{name}:{line}: not UTF-8 text (byte {raw[e.start]:#04x} at offset "
                        f"{e.start})") from None


def _formula_rows(specs: Sequence[str]) -> list[_Row]:
    """The formulas of the ``-F`` files: one a line, blank lines and ``#`` comments skipped."""
    from toolkit.errors import IltlError

    if list(specs).count("-") > 1:
        raise IltlError("-F -: standard input can be read only once")
    rows = []
    for spec in specs:
        name, text = _read_source(spec)
        for number, line in enumerate(text.split("\n"), start=1):
            line = line.rstrip("\r")
            stripped = line.strip()
            if stripped and not stripped.startswith("#"):
                rows.append(_Row(name, number, stripped, line))
    return rows


def _parse_rows(rows: list[_Row], aps: Sequence[str], stats: bool) -> None:
    """Parse each row's line and apply the ``--ap`` definitions whose names it has; a row that
    does not parse fails (without ``--stats``, the command stops at the first one)."""
    from automata import substitute
    from automata.syntax import FormulaSyntaxError, parse
    from toolkit.errors import IltlError

    definitions = {name: _parse_relation(name, rel) for name, rel in _ap_specs(aps)}
    used: set[str] = set()
    seen: set[str] = set()
    for row in rows:
        try:
            try:
                phi = parse(row.source)
            except FormulaSyntaxError as e:
                raise _syntax_error(e, row.file, row.line) from e
            names = _prop_names(phi)
            seen |= names
            mapping: dict[Any, object] = {n: f for n, f in definitions.items() if n in names}
            used |= mapping.keys()
            row.phi = substitute(phi, mapping) if mapping else phi
        except IltlError as e:
            if not stats:
                raise
            row.phi = None
            row.fail(e)
    unused = [n for n in definitions if n not in used]
    if unused and any(row.phi is not None for row in rows):
        known = ", ".join(sorted(seen)) or "none"
        raise IltlError(f"--ap {unused[0]}: no formula has a proposition {unused[0]!r} "
                        f"(their abstract propositions: {known})")


def _stderr_is_tty() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _translate_batch(args: argparse.Namespace) -> int:
    """``iltl translate -F FILE ...`` and ``--stats``: every formula with the same options;
    automata (all or nothing) or one table row per formula."""
    from automata.translator import translate
    from toolkit.errors import IltlError

    fmt = "" if args.stats else _output_format(args)
    if fmt in ("svg", "png", "pdf"):
        raise IltlError(f"--format {fmt} holds one picture: translate formulas one at a time "
                        "(or use hoa, json, dot, tikz or text with -F)")
    if args.files:
        rows = _formula_rows(args.files)
    else:  # a FORMULA (or a .hoa file) with --stats: a table of one row
        path = Path(args.formula)
        hoa = path.suffix.lower() == ".hoa" and path.exists()
        rows = [_Row("formula", 1, args.formula.strip(), args.formula, hoa=hoa)]
    _parse_rows([row for row in rows if not row.hoa], args.ap, bool(args.stats))
    _check_backend(args.bdd)
    model = load_model(args.model, constants=args.const) if args.simplex else None
    options = _translate_options(args)
    todo = [row for row in rows if row.status == "ok"]  # the rows that parsed
    if any(not row.hoa for row in todo):
        # the translator's first call imports modules: not to be counted in the first row
        translate("a", backend=options["backend"])
    progress = len(todo) > 1 and _stderr_is_tty()
    for k, row in enumerate(todo, start=1):
        if progress:
            short = row.formula if len(row.formula) <= 60 else row.formula[:57] + "..."
            print(f"iltl: [{k}/{len(todo)}] {row.where}: {short}", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            try:
                if row.hoa:
                    auto = _automaton(args, row.source)
                else:
                    auto = translate(row.phi, **options)
                if model is not None:
                    auto = _simplex(auto, model, f"{row.where}: " if args.files else "")
            except MemoryError as e:
                raise IltlError("out of memory; lower --memory-limit") from e
        except IltlError as e:
            if not args.stats:
                raise IltlError(f"{row.where}: {e}") from e
            row.fail(e)
        else:
            row.auto = auto
        finally:
            row.seconds = time.perf_counter() - t0
    if args.stats:
        _write_output(args, _stats_table([row.stats() for row in rows], args.stats))
        failed = sum(row.status != "ok" for row in rows)
        if failed:
            print(f"iltl: error: {failed} of {len(rows)} formulas failed (see the status "
                  "column)", file=sys.stderr)
            return EXIT_USAGE
        return 0
    autos = [row.auto for row in rows]
    if fmt == "json":
        text = json.dumps([a.to_dict() for a in autos], indent=1)
    else:  # HOA is a stream of automata, each ending with --END--
        text = ("\n" if fmt == "hoa" else "\n\n").join(_automaton_text(a, fmt) for a in autos)
    _write_output(args, (text + "\n").encode("utf-8") if text else b"")
    return 0


def _stats_table(rows: list[dict[str, Any]], fmt: str) -> bytes:
    if fmt == "json":
        body = ",\n".join(json.dumps(r, ensure_ascii=False) for r in rows)
        return (f"[\n{body}\n]\n" if rows else "[]\n").encode("utf-8")
    import csv
    import io

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(STATS_COLUMNS)
    for r in rows:
        writer.writerow(["" if r[c] is None else str(r[c]).lower() if isinstance(r[c], bool)
                         else r[c] for c in STATS_COLUMNS])
    return out.getvalue().encode("utf-8")


def _cmd_render(args: argparse.Namespace) -> int:
    from automata.draw import render

    if Path(args.source).suffix.lower() in (".gv", ".dot") and Path(args.source).exists():
        return _render_dot_file(Path(args.source), args.output, args.timeout)
    auto = _automaton(args, args.source)
    render(auto, args.output, timeout=args.timeout)
    print(f"wrote {args.output} ({auto.n_states} states)")
    return 0


def _render_dot_file(source: Path, output: Path, timeout: float) -> int:
    """``iltl render FILE.gv -o OUT``: Graphviz text laid out by the project's renderer."""
    from automata.draw import render_source
    from toolkit.errors import IltlError
    from toolkit.fileio import atomic_write_bytes

    fmt = output.suffix.lower().lstrip(".")
    if fmt not in ("svg", "png", "pdf"):
        raise IltlError(f"{output}: a DOT source renders to .svg, .png or .pdf")
    try:
        text = source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise IltlError(f"{source}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    atomic_write_bytes(output, render_source(text, fmt, timeout=timeout, what=str(source),
                                             error=IltlError))
    print(f"wrote {output}")
    return 0


def _cmd_domain(args: argparse.Namespace) -> int:
    from toolkit.cassandra import write_pomdp

    if Path(args.name).exists():
        from toolkit.errors import IltlError

        raise IltlError(f"{args.name}: expected a built-in domain name, not a file")
    model = load_model(args.name)
    write_pomdp(model, args.output)
    print(f"wrote {args.output} ({model.n_states} states, {model.n_actions} actions)")
    return 0


def _product(args: argparse.Namespace, model: POMDP) -> Any:
    from automata.translator import translate
    from toolkit.product import product

    phi = parse_formula(args.formula, args.ap, where="--formula")
    return product(model, translate(phi))


def load_policy(spec: str, prod: Any) -> Any:
    """A policy from ``--policy``: ``action:NAME``, a SARSOP ``.policy`` file, or a ``.json``
    file (a finite-state controller, or a policy saved by ``iltl solve``)."""
    from toolkit.errors import IltlError

    model = prod.model
    if spec.startswith("action:"):
        a = model.action_index(spec.partition(":")[2])
        return lambda b: a
    path = Path(spec)
    if not path.exists():
        raise IltlError(f"--policy {spec}: no such file (or give action:NAME)")
    if path.suffix.lower() == ".policy":
        from toolkit.policy import read_sarsop_policy

        return read_sarsop_policy(path, model)
    if path.suffix.lower() != ".json":
        raise IltlError(f"--policy {spec}: expected a .json or .policy file, or action:NAME")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise IltlError(f"{path}: cannot read: {e}") from None
    except json.JSONDecodeError as e:
        raise IltlError(f"{path}:{e.lineno}:{e.colno}: not JSON: {e.msg}") from None
    if isinstance(data, dict) and data.get("kind") == "finite-state-controller":
        return _read_fsc(path, data, model)
    from toolkit.learned import load_policy as load_learned

    return load_learned(path, prod)


def _read_fsc(path: Path, data: dict[str, Any], model: POMDP) -> Any:
    """``{"kind": "finite-state-controller", "initial": 0, "nodes": [{"action": NAME,
    "next": {OBSERVATION: NODE, ...}}, ...]}`` with the model's action and observation names."""
    from toolkit.errors import IltlError
    from toolkit.policy import FiniteStateController

    nodes = data.get("nodes")
    if not isinstance(nodes, list) or not nodes:
        raise IltlError(f"{path}: field 'nodes' must be a non-empty list")
    actions: list[int] = []
    rows: list[tuple[int, ...]] = []
    for i, node in enumerate(nodes):
        if not isinstance(node, dict) or "action" not in node or "next" not in node:
            raise IltlError(f"{path}: nodes[{i}] needs fields 'action' and 'next'")
        try:
            actions.append(model.action_index(node["action"]))
        except Exception as e:
            raise IltlError(f"{path}: nodes[{i}].action: {e}") from None
        nxt = node["next"]
        if not isinstance(nxt, dict) or set(nxt) != set(model.observations):
            raise IltlError(f"{path}: nodes[{i}].next must map each observation of the model "
                            f"({', '.join(model.observations)}) to a node")
        row = tuple(nxt[o] for o in model.observations)
        if not all(isinstance(t, int) and 0 <= t < len(nodes) for t in row):
            raise IltlError(f"{path}: nodes[{i}].next: node numbers are 0..{len(nodes) - 1}")
        rows.append(row)
    initial = data.get("initial", 0)
    if not isinstance(initial, int) or not 0 <= initial < len(nodes):
        raise IltlError(f"{path}: field 'initial' must be a node number 0..{len(nodes) - 1}")
    return FiniteStateController(tuple(actions), tuple(rows), initial)


def _cmd_verify(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import IltlError

    for name in ("max_nodes", "max_depth", "runs", "horizon", "window", "workers"):
        v = getattr(args, name)
        if v is not None and v < (1 if name in ("runs", "workers") else 0):
            raise IltlError(f"--{name.replace('_', '-')} must be positive, got {v}")
    if args.max_seconds is not None and args.max_seconds <= 0:
        raise IltlError(f"--max-seconds must be positive, got {args.max_seconds}")
    if not 0 <= args.tolerance < 1:
        raise IltlError(f"--tolerance must be in [0, 1), got {args.tolerance}")
    if args.graph is not None:
        _check_graph_suffix(args.graph)
    if args.storm_chain is not None and args.method == "montecarlo":
        raise IltlError("--storm-chain exports the exact analysis' graph: use --method exact "
                        "or both")
    model = _model_from_args(args)
    prod = _product(args, model)
    policy = load_policy(args.policy, prod)
    _write_fsc(args, policy, prod)
    progress = not args.quiet and sys.stderr.isatty()
    results = []
    if args.method in ("exact", "both"):
        from verification.exact import verify_exact

        res = verify_exact(prod, policy, epsilon=args.epsilon, tolerance=args.tolerance,
                           max_nodes=args.max_nodes, max_depth=args.max_depth,
                           max_seconds=args.max_seconds, compare_max=not args.no_max,
                           order=args.order, progress=progress, on_graph=_on_graph(args))
        results.append(res)
    if args.method in ("montecarlo", "both"):
        from verification.montecarlo import verify_montecarlo

        kw: dict[str, Any] = {}
        if args.horizon is not None:
            kw["horizon"] = args.horizon
        if args.window is not None:
            kw["window"] = args.window
        res = verify_montecarlo(prod, policy, epsilon=args.epsilon, runs=args.runs,
                                precision=args.precision, confidence=args.confidence,
                                rng=np.random.default_rng(args.seed), workers=args.workers,
                                progress=progress, **kw)
        results.append(res)
    for res in results:
        print(res.to_json() if args.json else str(res))
    return 0


def _on_graph(args: argparse.Namespace) -> Any:
    """What ``iltl verify`` does with the explored graph: ``--graph`` and ``--storm-chain``."""
    if args.graph is None and args.storm_chain is None:
        return None

    def on_graph(g: Any) -> None:
        if args.graph is not None:
            _export_graph(g, args.graph)
        if args.storm_chain is not None:
            from verification.export import write_chains

            for p in write_chains(g, args.storm_chain, kind=args.storm_chain_kind,
                                  description=str(args.policy)):
                print(f"wrote {p}", file=sys.stderr)

    return on_graph


def _write_fsc(args: argparse.Namespace, policy: Any, prod: Any) -> None:
    """``--fsc-json``: the controller being verified, when it is a finite-state controller."""
    from toolkit.errors import IltlError
    from toolkit.policy import FiniteStateController

    if args.fsc_json is None:
        return
    if not isinstance(policy, FiniteStateController):
        raise IltlError(f"--fsc-json: {args.policy} is not a finite-state controller")
    from verification.export import write_fsc_json

    path = write_fsc_json(policy, prod.model, args.fsc_json, layout=args.fsc_layout)
    print(f"wrote {path}", file=sys.stderr)


_GRAPH_SUFFIXES = (".dot", ".gv", ".graphml", ".svg", ".png", ".pdf")


def _check_graph_suffix(path: Path) -> None:
    from toolkit.errors import IltlError

    if path.suffix.lower() not in _GRAPH_SUFFIXES:
        raise IltlError(f"--graph {path}: use .dot, .graphml, .svg, .png or .pdf")


def _export_graph(g: Any, path: Path) -> None:
    """Write the explored belief graph ``g`` as DOT, GraphML or a picture, by suffix."""
    from verification import graph as vgraph

    suffix = path.suffix.lower()
    if suffix in (".dot", ".gv"):
        from toolkit.fileio import atomic_write_text

        atomic_write_text(path, vgraph.to_dot(g))
    elif suffix == ".graphml":
        vgraph.to_graphml(g, path)
    else:
        vgraph.render(g, path)
    print(f"wrote {path} ({g.n_nodes} nodes)", file=sys.stderr)


def _cmd_solve(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import IltlError
    from toolkit.learner import learn

    if args.budget <= 0:
        raise IltlError(f"--budget must be positive, got {args.budget}")
    if args.max_iterations is not None and args.max_iterations < 1:
        raise IltlError(f"--max-iterations must be positive, got {args.max_iterations}")
    if args.verify_seconds is not None and args.verify_seconds <= 0:
        raise IltlError(f"--verify-seconds must be positive, got {args.verify_seconds}")
    if args.verify_seconds is not None and args.refine:
        raise IltlError("--verify-seconds goes with --no-refine: the refine loop verifies "
                        "every round within --budget")
    if args.verify_runs < 0 or args.verify_runs == 1:
        raise IltlError(f"--verify-runs must be 0 or at least 2, got {args.verify_runs}")
    model = _model_from_args(args)
    prod = _product(args, model)
    if args.sarsop is not None:
        from toolkit.learned import is_trivial

        if not is_trivial(prod):
            # refused before learning, so that no policy file is left behind by a failed run
            raise IltlError("--sarsop needs the formula true: a constrained policy's choice "
                            "depends on the LDBA state, which alpha-vector files cannot hold")
    quiet = args.quiet or args.json
    kw: dict[str, Any] = {}
    if args.max_iterations is not None:
        kw["max_iterations"] = args.max_iterations
    learn_rng, verify_rng = np.random.default_rng(args.seed).spawn(2)
    opts = dict(mode=args.mode, qp=args.qp,
                filter_model="estimated" if args.estimate_model else "given", **kw)
    refined = None
    if args.refine:
        from verification.refine import learn_verified

        refined = learn_verified(
            prod, rng=learn_rng, max_seconds=args.budget, learner_progress=False,
            progress=None if quiet else (lambda r: print(r.line(), file=sys.stderr,
                                                         flush=True)), **opts)
        res = refined.learned
    else:
        res = learn(prod, max_seconds=args.budget, rng=learn_rng, progress=not quiet, **opts)
    saved, _ = res.policy.save(args.output)  # adds .json when the name lacks it
    if args.sarsop is not None:
        from toolkit.policy import write_sarsop_policy

        write_sarsop_policy(res.policy.to_alpha_policy(), args.sarsop, model.name)
    report = _verify_learned(args, prod, res, verify_rng, quiet,
                             None if refined is None else refined.verified)
    if args.json:
        out = {
            "model": model.name, "formula": args.formula, "mode": res.mode, "qp": res.qp,
            "filter_model": res.filter_model, **report.to_dict(),
            "iterations": res.iterations, "alpha_vectors": res.alpha_vectors,
            "records": res.records, "beliefs": res.nodes, "merged_beliefs": res.merged_beliefs,
            "residual": res.residual, "converged_on_graph": res.converged,
            "seconds": round(res.seconds, 4), "seed": args.seed, "policy": str(saved),
            "notes": list(res.notes),
        }
        if refined is not None:
            out["refine"] = {"stopped": refined.stopped, "seconds": round(refined.seconds, 4),
                             "rounds": [dataclasses.asdict(r) for r in refined.rounds]}
        print(json.dumps(out))
    else:
        if refined is not None:
            print(refined.summary())
        print(res.summary())
        for note in res.notes:
            print(f"  note: {note}")
        print(report)
        print(f"wrote {saved} and {saved.with_suffix('.npz').name}")
    return 0


def _verify_learned(args: argparse.Namespace, prod: Any, res: Any, rng: Any,
                    quiet: bool, exact: Any = None) -> Any:
    """The returned policy's figures, as the verifiers show them (``iltl solve``); ``exact``:
    its exact verification when the refine loop made one."""
    from verification.report import verify_policy

    if exact is not None:
        return verify_policy(prod, res.policy, rng=rng, runs=args.verify_runs,
                             reward_runs=min(args.verify_runs, 500), learned=res, exact=exact)
    secs = args.verify_seconds
    if secs is None:
        secs = min(60.0, max(5.0, 0.5 * args.budget))
    if not quiet:
        print(f"verifying the returned policy (up to {secs:g} s) ...", file=sys.stderr)
    return verify_policy(prod, res.policy, rng=rng, max_seconds=secs, runs=args.verify_runs,
                         reward_runs=min(args.verify_runs, 500), learned=res)


def _cmd_run(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import IltlError
    from toolkit.simulate import HistoryRecorder, simulate

    if args.steps < 0:
        raise IltlError(f"--steps must be >= 0, got {args.steps}")
    model = _model_from_args(args)
    formula = args.formula
    if formula is None:
        formula = _saved_formula(args.policy)
    args.formula = formula
    prod = _product(args, model)
    ctrl = _run_controller(load_policy(args.policy, prod), prod)
    # one run of the closed loop, recorded: epsilon-moves are rows of their own, at the time
    # of the step they precede
    rec = HistoryRecorder(beliefs=False)
    run = simulate(prod, ctrl, np.random.default_rng(args.seed), horizon=args.steps,
                   recorder=rec)
    total = float(run.returns[0])
    rows: list[dict[str, Any]] = [
        {"t": h.t, "action": h.action_name,
         "observation": None if h.observation is None else model.observations[h.observation],
         "reward": h.reward, "ldba_state": h.q, "accepting": bool(prod.is_accepting(h.q)),
         "state": model.states[h.state]}
        for h in rec.history(0)
    ]
    if args.json:
        print(json.dumps({"model": model.name, "formula": formula, "seed": args.seed,
                          "steps": rows, "discounted_return": total}))
        return 0
    print(f"{'t':>3}  {'action':<14} {'observation':<14} {'reward':>8}  {'q':>3}  hidden state")
    for row in rows:
        mark = "*" if row["accepting"] else " "
        print(f"{row['t']:>3}  {row['action']:<14} {str(row['observation'] or '-'):<14} "
              f"{row['reward']:>8.3g}  {row['ldba_state']:>3}{mark} {row['state']}")
    print(f"discounted return {total:.6g} over {args.steps} steps (* = accepting LDBA state, "
          "eps = an epsilon-move of the LDBA)")
    return 0


def _run_controller(policy: Any, prod: Any) -> Any:
    """The controller ``iltl run`` executes, playing its epsilon-moves as product actions so
    that the trace can show them: a learned policy's own (``controller(epsilon="policy")``,
    the run of the LDBA it tracks), otherwise the rule "first"."""
    import inspect

    from toolkit.policy import as_controller

    make = getattr(policy, "controller", None)
    if callable(make) and "epsilon" in inspect.signature(make).parameters:
        return make(prod, epsilon="policy")
    return as_controller(policy, prod, epsilon="first")


def _saved_formula(spec: str) -> str:
    """The formula a policy file was learned for: ``ldba.formula`` of a file written by
    :meth:`toolkit.learned.LearnedPolicy.save`; ``true`` for other policies."""
    path = Path(spec)
    if path.suffix.lower() == ".json" and path.exists():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return "true"
        if isinstance(data, dict):
            ldba = data.get("ldba")
            if isinstance(ldba, dict) and isinstance(ldba.get("formula"), str):
                return str(ldba["formula"])
            if isinstance(data.get("formula"), str):
                return str(data["formula"])
    return "true"


def _cmd_demo(args: argparse.Namespace) -> int:
    from toolkit.demo import run_demo
    from toolkit.errors import IltlError

    if args.budget <= 0 or args.runs < 10:
        raise IltlError("--budget must be positive and --runs at least 10")
    return run_demo(seed=args.seed, budget=args.budget, output=args.output, runs=args.runs)


if __name__ == "__main__":
    raise SystemExit(main())
