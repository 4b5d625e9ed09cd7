"""The ``iltl`` command.

Heavy modules (numpy, scipy, sympy, cvxpy, networkx) are imported inside the commands, so that
``iltl --help`` starts fast. Errors caused by the user's input print one line,
``iltl: error: ...``, and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toolkit.model import POMDP

EXIT_USAGE = 2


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
        help="a .pomdp file, or a built-in domain: tiger, gridworld, tag, rocksample "
        "(rocksample:N,K for other sizes)",
    )
    p.add_argument(
        "--renormalize",
        action="store_true",
        help="divide rows of T, O and start by their sums (for files with rounded numbers)",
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

    p = sub.add_parser("demo", help="run the pipeline on the built-in grid world and explain it")
    _common(p)
    p.add_argument("--steps", type=int, default=8, help="steps to simulate (default 8)")
    p.add_argument("-o", "--output", type=Path, help="also write the demo model to this .pomdp")
    p.set_defaults(run=_cmd_demo)

    p = sub.add_parser("info", help="load a model, validate it and summarise it")
    _model_arg(p)
    _common(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_cmd_info)

    p = sub.add_parser("simulate", help="simulate runs of a model under a simple policy")
    _model_arg(p)
    _common(p)
    p.add_argument("--steps", type=int, default=10, help="steps per run (default 10)")
    p.add_argument("--runs", type=int, default=1, help="number of runs (default 1)")
    p.add_argument(
        "--action",
        help="always take this action (name or index); default: uniformly random actions",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_cmd_simulate)

    formats = ["hoa", "dot", "svg", "png", "pdf", "tikz", "json", "text"]
    p = sub.add_parser(
        "translate",
        help="translate an iLTL formula to an LDBA (HOA on standard output by default)",
        description="Translate an iLTL formula to a limit-deterministic Büchi automaton.",
    )
    p.add_argument("formula", metavar="FORMULA", help="e.g. 'F G (P(hazard) < 0.1)'")
    p.add_argument("--format", choices=formats, default=None,
                   help="output format (default: from the -o suffix, else hoa)")
    p.add_argument("-o", "--output", type=Path, help="write here instead of standard output")
    _ap_args(p)
    p.add_argument("--model", help="a model (file or built-in domain) for --simplex")
    p.add_argument("--simplex", action="store_true",
                   help="drop letters no belief of --model can produce (linear relations: LP)")
    p.add_argument("--state-limit", type=int, default=None,
                   help="stop with an error beyond this many states (default 20000)")
    _common(p)
    p.set_defaults(run=_cmd_translate)

    p = sub.add_parser("render", help="draw an automaton (from a formula or a .hoa file)")
    p.add_argument("source", metavar="FORMULA|FILE.hoa")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="the picture: .svg, .png, .pdf, .dot or .tex (TikZ)")
    _ap_args(p)
    p.add_argument("--timeout", type=float, default=10.0, help="layout time limit in seconds")
    _common(p)
    p.set_defaults(run=_cmd_render)

    p = sub.add_parser("domain", help="write a built-in domain as a .pomdp file")
    p.add_argument(
        "name", metavar="NAME", help="tiger, gridworld, tag, rocksample or rocksample:N,K"
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="the .pomdp file to write")
    _common(p)
    p.set_defaults(run=_cmd_domain)
    return parser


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


# -- commands ------------------------------------------------------------------------------------


def load_model(spec: str, renormalize: bool = False) -> POMDP:
    """A model from a file path, or from a built-in domain name (``rocksample:7,8``)."""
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


def _cmd_info(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    model = load_model(args.model, args.renormalize)
    info = _summary(model) | {"load_seconds": round(time.perf_counter() - t0, 4)}
    if args.json:
        print(json.dumps(info))
        return 0
    width = max(len(k) for k in info)
    for k, v in info.items():
        if k == "regions":
            v = "; ".join(f"{r}: {' '.join(m)}" for r, m in v.items()) or "none"
        print(f"{k.replace('_', ' '):<{width}}  {v}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from toolkit.errors import IltlError
    from toolkit.simulate import rollout

    if args.steps < 0 or args.runs < 1:
        raise IltlError("--steps must be >= 0 and --runs >= 1")
    model = load_model(args.model, args.renormalize)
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


def parse_formula(text: str, aps: Sequence[str] = (), where: str = "formula") -> Any:
    """Parse a formula and apply ``--ap NAME=RELATION`` definitions; one-line errors."""
    from automata import substitute
    from automata.formula import Prop, atoms
    from automata.syntax import FormulaSyntaxError, parse
    from toolkit.errors import IltlError

    def _parse(t: str, label: str) -> Any:
        try:
            return parse(t)
        except FormulaSyntaxError as e:
            raise IltlError(f"{label}:{e.line}:{e.column}: {e.reason}") from None

    phi = _parse(text, where)
    mapping: dict[Any, object] = {}
    names = {a.name for a in atoms(phi) if isinstance(a, Prop)}
    for spec in aps:
        name, eq, rel = spec.partition("=")
        name = name.strip()
        if not eq or not name:
            raise IltlError(f"--ap {spec!r}: expected NAME=RELATION")
        if name not in names:
            known = ", ".join(sorted(names)) or "none"
            raise IltlError(f"--ap {name}: the formula has no proposition {name!r} "
                            f"(its abstract propositions: {known})")
        mapping[name] = _parse(rel, f"--ap {name}")
    return substitute(phi, mapping) if mapping else phi


def _automaton(args: argparse.Namespace, source: str) -> Any:
    from automata.translator import DEFAULT_STATE_LIMIT, translate

    path = Path(source)
    if path.suffix.lower() == ".hoa" and path.exists():
        from automata.hoa import from_hoa

        try:
            text = path.read_text(encoding="utf-8")
        except OSError as e:
            from toolkit.errors import IltlError

            raise IltlError(f"{path}: cannot read: {e.strerror}") from None
        return from_hoa(text, file=str(path))
    phi = parse_formula(source, args.ap)
    limit = getattr(args, "state_limit", None) or DEFAULT_STATE_LIMIT
    return translate(phi, state_limit=limit)


def _cmd_translate(args: argparse.Namespace) -> int:
    from toolkit.errors import IltlError
    from toolkit.fileio import atomic_write_bytes

    auto = _automaton(args, args.formula)
    if args.simplex:
        if not args.model:
            raise IltlError("--simplex needs --model MODEL (the simplex is over its states)")
        from automata.simplex import restrict_to_simplex

        auto, report = restrict_to_simplex(auto, load_model(args.model))
        print(f"simplex: removed {report.cubes_removed} of {report.cubes_checked} letter "
              f"cubes, {report.edges_removed} edges; {report.states_before} -> "
              f"{report.states_after} states", file=sys.stderr)
    fmt = args.format
    if fmt is None:
        suffix = args.output.suffix.lower().lstrip(".") if args.output else ""
        fmt = {"tex": "tikz", "gv": "dot", "txt": "text"}.get(suffix, suffix) or "hoa"
        if fmt not in ("hoa", "dot", "svg", "png", "pdf", "tikz", "json", "text"):
            raise IltlError(f"{args.output}: unknown output suffix; pass --format")
    if fmt in ("svg", "png", "pdf"):
        from automata.draw import render_bytes

        data = render_bytes(auto, fmt)
        if fmt != "svg" and args.output is None:
            raise IltlError(f"--format {fmt} is binary: pass -o FILE")
    else:
        text = {
            "hoa": auto.to_hoa,
            "dot": auto.to_dot,
            "tikz": auto.to_tikz,
            "json": lambda: json.dumps(auto.to_dict(), indent=1),
            "text": auto.to_text,
        }[fmt]()
        data = (text.rstrip("\n") + "\n").encode("utf-8")
    if args.output is None:
        sys.stdout.write(data.decode("utf-8"))
    else:
        atomic_write_bytes(args.output, data)
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from automata.draw import render

    auto = _automaton(args, args.source)
    render(auto, args.output, timeout=args.timeout)
    print(f"wrote {args.output} ({auto.n_states} states)")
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


def _cmd_demo(args: argparse.Namespace) -> int:
    from toolkit.demo import run_demo

    return run_demo(seed=args.seed, steps=args.steps, output=args.output)


if __name__ == "__main__":
    raise SystemExit(main())
