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
# # 2. iLTL formulas and their automata
#
# iLTL is LTL over beliefs: its atomic propositions are relations over the belief `b`, such as
# `P(hazard) < 0.1`, and may be nonlinear (`max`, `entropy`, products). This notebook shows
# where propositions hold on a belief space, parses the paper's example, labels beliefs with
# it (the paper's eq. "labels"), checks it on a sequence of beliefs, and translates it to a
# limit-deterministic Büchi automaton (LDBA), drawn as a diagram and written as HOA.

# %%
import matplotlib.pyplot as plt
import numpy as np

from automata import atoms, evaluate, labeler, parse, translate
from toolkit.domains import gridworld, tiger
from toolkit.simulate import rollout

# %% [markdown]
# ## Propositions are regions of the belief simplex
# Tiger has two states, so a belief is one number, `P(tiger-left)`. Two propositions: "confident
# about the tiger" (`max` of the two probabilities above 0.9, nonlinear) and "still uncertain"
# (the entropy above 0.3 nats). The formula says: stay uncertain until confident, and be
# confident in the end.

# %%
m = tiger()
psi = parse("(entropy(b) > 0.3) U (max(P(tiger-left), P(tiger-right)) > 0.9)")
psi  # shows itself in the paper's notation (LaTeX) in Jupyter

# %%
p = np.linspace(0.0, 1.0, 1001)
B = np.stack([p, 1.0 - p], axis=1)
bits = labeler(psi, m).labels(B)  # one column per proposition, in the order of atoms(psi)
with np.errstate(divide="ignore", invalid="ignore"):
    H = -np.nansum(B * np.log(B), axis=1)

fig, ax = plt.subplots(figsize=(9, 3.3))
ax.plot(p, B.max(axis=1), color="tab:purple", label="max(P(tiger-left), P(tiger-right))")
ax.plot(p, H, color="tab:green", label="entropy(b) (nats)")
for k, (ap, colour) in enumerate(zip(atoms(psi), ("tab:green", "tab:purple"), strict=True)):
    ax.fill_between(p, -0.05 - 0.07 * k, -0.11 - 0.07 * k, where=bits[:, k], color=colour,
                    alpha=0.6, step="mid", label=f"where {ap} holds")
ax.axhline(0.9, color="tab:purple", ls=":", lw=1)
ax.axhline(0.3, color="tab:green", ls=":", lw=1)
ax.set(xlabel="belief P(tiger-left)", ylim=(-0.22, 1.02),
       title="two atomic propositions on Tiger's belief line")
ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
fig.tight_layout()

# %% [markdown]
# The labels come from the project's labeller (numpy code generated from the formula), not
# from the curves: the bands are exactly where each relation holds.
#
# ## The paper's example
# Eventually always safe, or eventually always at the goal.

# %%
phi = parse("F G (P(hazard) < 0.1) | F G (P(goal) > 0.8)")
phi

# %% [markdown]
# Relations are evaluated exactly as written; the negation of a relation is its complement.

# %%
model = gridworld()
lab = labeler(phi, model)
rng = np.random.default_rng(0)
beliefs = rng.dirichlet(np.ones(model.n_states), size=4)
print(lab.labels(beliefs))  # one row per belief, one column per proposition
print(lab.codes(beliefs))   # the same as letters: bit i is proposition i

# %% [markdown]
# A belief sequence that ends in the goal: a prefix, then a loop repeated forever.

# %%
goal = np.zeros(model.n_states)
goal[model.region("goal")[0]] = 1.0
hazard = np.zeros(model.n_states)
hazard[model.region("hazard")[0]] = 1.0
print(evaluate(phi, [model.p0], [goal], model=model))  # True: F G (P(goal) > 0.8)
print(evaluate(phi, [goal], [hazard], model=model))  # False: in the hazard forever

# %% [markdown]
# ## The LDBA
# The initial state waits, then guesses with an epsilon-jump which relation holds forever from
# then on (the paper's figure). Accepting states have a double circle; epsilon-edges are
# dashed.

# %% tags=["ldba"]
A = translate(phi)
print(repr(A))
A  # shows itself as SVG in Jupyter

# %% [markdown]
# As HOA (the format Spot and Owl read). HOA has no epsilon-edges: the jumps are folded into
# letter edges of the initial state (`[0] 1`, `[1] 2`), as Owl writes LDBAs (`docs/hoa.md`).

# %%
print(A.to_hoa())

# %% [markdown]
# ## Running the automaton on a belief sequence
# The automaton reads the label of the belief it leaves. Below, one simulated run of the grid
# world (north, then east) is labelled, and the automaton is run on its letters twice: once
# jumping at the start to the monitor of `G (P(hazard) < 0.1)`, once jumping to the monitor
# of `G (P(goal) > 0.8)` at the first step where the goal is believed. A monitor that reads a
# letter outside its guard dies (the implicit rejecting sink): here the belief in the hazard
# rises above 0.1 once, which kills the first guess, while the second one is accepting from
# its jump on.

# %%
def north_then_east(b):
    return "north" if b @ np.arange(16) // 4 < 3 else "east"


traj = rollout(model, north_then_east, 14, np.random.default_rng(0))
letters = [int(x) for x in lab.codes(traj.beliefs)]
t_goal = next(t for t, x in enumerate(letters) if x & 2)  # bit 1: P(goal) > 0.8
safe_monitor, goal_monitor = A.epsilon[A.initial]


def run_from(t_jump, target):
    """The automaton's state before reading each letter: in the initial state until t_jump,
    then jumping to target (None: dead)."""
    q, out = A.initial, []
    for t, x in enumerate(letters):
        if t == t_jump:
            q = target
        out.append(q)
        if q is not None and q != A.initial:
            q = A.step(q, x)
    return out


runs = {"jump to G (P(hazard) < 0.1) at t = 0": run_from(0, safe_monitor),
        f"jump to G (P(goal) > 0.8) at t = {t_goal}": run_from(t_goal, goal_monitor)}
for name, qs in runs.items():
    print(f"{name}: {qs}")

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True,
                               gridspec_kw={"height_ratios": [3, 2]})
t = np.arange(len(letters))
ax1.plot(t, traj.beliefs[:, model.region("hazard")].sum(axis=1), "o-", color="tab:red",
         label="P(hazard)")
ax1.plot(t, traj.beliefs[:, model.region("goal")].sum(axis=1), "o-", color="tab:green",
         label="P(goal)")
ax1.axhline(0.1, color="tab:red", ls=":", lw=1)
ax1.axhline(0.8, color="tab:green", ls=":", lw=1)
ax1.set(ylabel="belief", ylim=(-0.03, 1.03), title="one run of the grid world and its automaton")
ax1.legend(fontsize=8, loc="center left")
for k, qs in enumerate(runs.values()):
    alive = [q is not None for q in qs]
    y = np.full(len(qs), 1 - k, dtype=float)
    ax2.scatter(t[alive], y[alive], marker="s", s=60,
                c=["tab:blue" if q in A.accepting else "lightgray" for q in np.array(qs)[alive]])
    dead = ~np.array(alive)
    ax2.scatter(t[dead], y[dead], marker="x", s=40, color="black")
ax2.set_yticks([1, 0], list(runs), fontsize=7)
ax2.set(xlabel="step", ylim=(-0.6, 1.6))
ax2.scatter([], [], marker="s", color="tab:blue", label="accepting state")
ax2.scatter([], [], marker="s", color="lightgray", label="waiting (initial state)")
ax2.scatter([], [], marker="x", color="black", label="dead: no accepting run")
ax2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.35), ncol=3)
fig.tight_layout()

# %% [markdown]
# The product with the POMDP (notebook 3) tracks the automaton state beside the belief; there
# the epsilon-jumps are choices, made by the policy or by the verifier.
