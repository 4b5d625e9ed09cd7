# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 3. Verifying a policy under an iLTL constraint
#
# The product belief MDP pairs a belief with an LDBA state; a policy's satisfaction
# probability is the probability of visiting accepting product states infinitely often (a
# Büchi condition). This notebook verifies a hand-written policy on a grid world exactly (on
# the explored belief graph, with sound bounds) and by Monte Carlo (a sound confidence
# interval, and an estimate named as one), draws the explored graph, and shows how the exact
# bounds tighten with the exploration budget where the belief space is infinite.
#
# Every figure printed is either a sound bound or named an estimate.

# %%
import matplotlib.pyplot as plt
import networkx as nx
import numpy as np
from IPython.display import SVG, display

from automata import translate
from toolkit.domains import exact_landmark_gridworld, exits_gridworld
from toolkit.policy import BeliefPolicy, as_controller
from toolkit.product import SINK, product
from verification import verify_exact, verify_montecarlo
from verification.exact import ACCEPT, explore
from verification.graph import render_bytes, to_dot


def bounds(res):
    """A verification result's sound bounds, as printed in these notebooks."""
    return f"[{res.lower:.6f}, {res.upper:.6f}]"


# every cell is a landmark: beliefs are point masses, so the reachable belief set is finite;
# the goal is absorbing; a move slips to a neighbouring cell with probability 0.1
model = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
ldba = translate("G (P(hazard) < 0.5) & F G (P(goal) > 0.5)")
prod = product(model, ldba)
ldba

# %% [markdown]
# A policy that only sees beliefs: go east along the bottom row, then north. The LDBA's
# epsilon-moves are the verifier's to choose (the default rule, `"optimal"`), which gives the
# probability that the belief sequence satisfies the formula.

# %%
east, north, stay = (model.action_index(a) for a in ("east", "north", "stay"))


def along_the_edge(B):
    cell = np.argmax(np.atleast_2d(B), axis=1)
    x, y = cell % 3, cell // 3
    return np.where(x < 2, east, np.where(y < 2, north, stay))


edge = BeliefPolicy(lambda b: int(along_the_edge(b)[0]), batch=along_the_edge)
exact = verify_exact(prod, edge)
print(f"exact verification: sound bounds on P(satisfy) {bounds(exact)}, "
      f"{exact.nodes} nodes explored, frontier {exact.details['frontier']}")
print("  lower and upper are", exact.bounds_kind)

# %% [markdown]
# Monte Carlo simulates the true POMDP (hidden states and all). Its `lower`/`upper` are a
# sound 99% confidence interval for `P(satisfy)` (runs not decided within the horizon count
# as failing for one end and satisfying for the other); its `estimate` judges those runs by a
# heuristic and is named as an estimate. The interval must contain the exact value in all but
# about 1% of seeds.

# %%
mc = verify_montecarlo(prod, edge, rng=np.random.default_rng(0), runs=4000, horizon=100)
lo, hi = mc.estimate_interval
print(f"Monte Carlo ({mc.runs} runs): sound bounds on P(satisfy) {bounds(mc)} at 99% "
      f"confidence; estimate {mc.estimate:.6f}, 99% interval [{lo:.6f}, {hi:.6f}] "
      "(for the estimate's judgement, not a bound)")
print("  the estimate is:", mc.value_kind)
assert mc.lower <= exact.lower <= exact.upper <= mc.upper

# %% [markdown]
# More runs, narrower intervals. Each interval below comes from its own seeded runs; the
# exact value (the verified bounds, here equal) is the dashed line.

# %%
run_counts = [100, 300, 1000, 3000, 10000]
mcs = [verify_montecarlo(prod, edge, rng=np.random.default_rng(10 + k), runs=n, horizon=100)
       for k, n in enumerate(run_counts)]
for n, r in zip(run_counts, mcs, strict=True):
    print(f"{n:6d} runs: sound bounds on P(satisfy) {bounds(r)} (99% confidence)")

# %% tags=["montecarlo-intervals"]
fig, ax = plt.subplots(figsize=(6.5, 3.2))
mid = np.array([(r.lower + r.upper) / 2 for r in mcs])
half = np.array([(r.upper - r.lower) / 2 for r in mcs])
ax.errorbar(run_counts, mid, yerr=half, fmt="none", capsize=4, lw=2, color="tab:blue",
            label="Monte Carlo: sound 99% interval")
ax.axhline(exact.lower, color="black", ls="--", lw=1, label="exact (sound bounds, equal)")
ax.set(xscale="log", xlabel="runs", ylabel="P(satisfy)",
       title="Monte Carlo intervals against the exact value")
ax.legend(fontsize=8, loc="lower right")
fig.tight_layout()

# %% [markdown]
# The exact verifier also bounds the best any policy can do on the explored belief MDP
# (maximal end components, then maximal reachability): sound bounds as well.

# %%
best_lo, best_hi = exact.details["max_over_policies"]
print(f"this policy: sound bounds {bounds(exact)}; the best over all policies: sound bounds "
      f"[{best_lo:.6f}, {best_hi:.6f}]")

# %% [markdown]
# ## The explored belief graph
# The verifier's graph, drawn by depth from the root `(p0, q0)`. Nodes are coloured by their
# LDBA state; the verifier's epsilon-choices (dashed edges) are what make the graph an MDP.
# The accepting end component (thick green border) is where runs of the best epsilon-choices
# end up; the grey node is the rejecting sink (the automaton cannot accept any more: here,
# after the hazard was believed).

# %%
graph = explore(prod, as_controller(edge, prod))
print(f"{graph.n_nodes} nodes, {graph.n_edges} edges, frontier: {int(graph.frontier.sum())}")

# %% tags=["belief-graph"]
G = graph.to_networkx()
in_component = graph.accepting_components("reject")
pos = nx.multipartite_layout(G, subset_key="depth")
q_colours = {0: "#9ecae1", 1: "#fdd0a2", SINK: "#d9d9d9", ACCEPT: "#a1d99b"}
labels = {}
for i in G.nodes:
    q = int(graph.automaton_states[i])
    if q == SINK:
        labels[i] = f"{i}\nreject"
    else:
        cell = model.states[int(np.argmax(graph.belief(i)))]
        labels[i] = f"{i}\n{cell}"

fig, ax = plt.subplots(figsize=(11, 5))
epsilon = [(u, v) for u, v, d in G.edges(data=True) if d["observation"] == ""]
steps = [(u, v) for u, v, d in G.edges(data=True) if d["observation"] != ""]
nx.draw_networkx_edges(G, pos, edgelist=steps, ax=ax, alpha=0.5, arrowsize=8,
                       connectionstyle="arc3,rad=0.08", node_size=900)
nx.draw_networkx_edges(G, pos, edgelist=epsilon, ax=ax, style="dashed", edge_color="tab:purple",
                       arrowsize=8, connectionstyle="arc3,rad=0.08", node_size=900)
nx.draw_networkx_nodes(G, pos, ax=ax, node_size=900,
                       node_color=[q_colours[int(graph.automaton_states[i])] for i in G.nodes],
                       edgecolors=["tab:green" if in_component[i] else "black" for i in G.nodes],
                       linewidths=[3.5 if in_component[i] else 0.8 for i in G.nodes])
nx.draw_networkx_labels(G, pos, labels, ax=ax, font_size=7)
for q, name in ((0, "q = 0: waiting (initial component)"), (1, "q = 1: accepting monitor"),
                (SINK, "rejecting sink")):
    ax.scatter([], [], s=120, color=q_colours[q], edgecolors="black", label=name)
ax.scatter([], [], s=120, color="white", edgecolors="tab:green", linewidths=3,
           label="accepting end component")
ax.plot([], [], ls="--", color="tab:purple", label="epsilon-choice of the verifier")
ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
ax.set_title("explored product belief graph (left to right: depth from (p0, q0))")
ax.axis("off")
fig.tight_layout()

# %% [markdown]
# The same graph as the project draws it (Graphviz, SVG): every node with its automaton state
# and most likely states, every edge with its action, observation and probability. Accepting
# end components are filled green, the rejecting node grey. DOT and GraphML exports
# (`verification.graph.to_dot`, `to_graphml`) open in any graph viewer.

# %% tags=["belief-graph-svg"]
display(SVG(render_bytes(graph, "svg", top_states=1)))

# %%
print(to_dot(graph)[:300], "...")

# %% [markdown]
# ## Bounds that tighten with the budget
# Where observations are noisy the reachable belief set is infinite, and the verifier explores
# at most `max_nodes` nodes, most probable first; the unexplored frontier counts as failing for
# `lower` and as satisfying for `upper`, so both stay sound at any budget. The grid world of
# the demo: noisy sensing, the hazard and the goal end the task; the policy goes north, then
# east.

# %%
exits = exits_gridworld()
prod_exits = product(exits, translate("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)"))
row_of = np.arange(16) // 4
up, right = exits.action_index("north"), exits.action_index("east")


def north_then_east(B):
    rows = np.atleast_2d(B) @ row_of
    return np.where(rows < 3, up, right)


climber = BeliefPolicy(lambda b: int(north_then_east(b)[0]), batch=north_then_east)
budgets = [300, 1000, 3000, 10000, 30000]
by_budget = [verify_exact(prod_exits, climber, max_nodes=n, compare_max=False) for n in budgets]
for n, r in zip(budgets, by_budget, strict=True):
    print(f"max_nodes {n:6d}: sound bounds on P(satisfy) {bounds(r)}")
mc_exits = verify_montecarlo(prod_exits, climber, rng=np.random.default_rng(1), runs=4000,
                             horizon=100)
print(f"Monte Carlo ({mc_exits.runs} runs): sound bounds on P(satisfy) {bounds(mc_exits)} at "
      f"99% confidence; estimate {mc_exits.estimate:.6f} (horizon rule)")

# %% tags=["bounds-vs-budget"]
fig, ax = plt.subplots(figsize=(6.5, 3.4))
ax.fill_between(budgets, [r.lower for r in by_budget], [r.upper for r in by_budget],
                color="tab:blue", alpha=0.25, label="exact: sound bounds")
ax.plot(budgets, [r.lower for r in by_budget], "o-", color="tab:blue")
ax.plot(budgets, [r.upper for r in by_budget], "o-", color="tab:blue")
ax.axhspan(mc_exits.lower, mc_exits.upper, color="tab:orange", alpha=0.3,
           label="Monte Carlo: sound 99% interval")
ax.set(xscale="log", xlabel="max_nodes (exploration budget)", ylabel="P(satisfy)",
       ylim=(-0.02, 1.02), title="exact bounds against the exploration budget")
ax.legend(fontsize=8, loc="lower right")
fig.tight_layout()
