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
# # iLTL formulas and their automata
#
# iLTL is LTL over beliefs: its atomic propositions are relations over the belief `b`, such as
# `P(hazard) < 0.1`. This notebook parses the paper's example, labels beliefs with it (the
# paper's eq. "labels"), checks it on a sequence of beliefs, and translates it to a
# limit-deterministic Büchi automaton (LDBA), shown as a diagram and as HOA.

# %%
import numpy as np

from automata import evaluate, labeler, parse, translate
from toolkit.domains import gridworld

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
# The LDBA: the initial state waits, then guesses with an epsilon-jump which relation holds
# forever from then on (the paper's figure).

# %%
A = translate(phi)
print(repr(A))
A  # shows itself as SVG in Jupyter

# %%
print(A.to_hoa())

# %% [markdown]
# The automaton reads the labels of the beliefs it leaves. Following a run on letters:

# %%
letters = [int(x) for x in lab.codes(np.array([model.p0, goal, goal, goal]))]
q = A.epsilon[A.initial][1]  # jump to the goal monitor
for x in letters[1:]:
    q = A.step(q, x)
    print(x, "->", q, "(accepting)" if q in A.accepting else "")
