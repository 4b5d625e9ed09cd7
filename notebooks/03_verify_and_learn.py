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
# # Verifying and learning policies under an iLTL constraint
#
# The product belief MDP pairs a belief with an LDBA state; a policy's satisfaction probability
# is the probability of visiting accepting product states infinitely often (a Büchi
# condition). This notebook verifies two policies on a grid world, exactly and by Monte Carlo,
# then learns one with the paper's Algorithm 1 and checks the learner's claim independently.

# %%
import numpy as np

from automata import translate
from toolkit.domains import exact_landmark_gridworld
from toolkit.policy import BeliefPolicy
from toolkit.product import product
from verification import verify_exact, verify_montecarlo

# every cell is a landmark: beliefs are point masses, so the reachable belief set is finite
# the goal is absorbing; a move slips to a neighbouring cell with probability 0.1
model = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
ldba = translate("G (P(hazard) < 0.5) & F G (P(goal) > 0.5)")
prod = product(model, ldba)
ldba

# %% [markdown]
# A policy that only sees beliefs: go east along the bottom row, then north. The LDBA's
# epsilon-moves are the verifier's to choose (the default "optimal" rule), which gives the
# probability that the belief sequence satisfies the formula.

# %%
east, north, stay = (model.action_index(a) for a in ("east", "north", "stay"))


def along_the_edge(B):
    cell = np.argmax(np.atleast_2d(B), axis=1)
    x, y = cell % 3, cell // 3
    return np.where(x < 2, east, np.where(y < 2, north, stay))


edge = BeliefPolicy(lambda b: int(along_the_edge(b)[0]), batch=along_the_edge)
exact = verify_exact(prod, edge)
print(exact)

# %% [markdown]
# Monte Carlo simulates the true POMDP (hidden states and all) and gives a 99% interval; it
# must contain the exact value in all but about 1% of seeds.

# %%
mc = verify_montecarlo(prod, edge, rng=np.random.default_rng(0), runs=4000, horizon=100)
print(mc)
assert mc.lower <= exact.value <= mc.upper

# %% [markdown]
# The exact verifier also reports the best any policy can do on the explored belief MDP
# (maximal end components, then maximal reachability):

# %%
print("this policy:", exact.value, " best over all policies:", exact.details["max_over_policies"])

# %% [markdown]
# ## Learning
# `learn` maximises satisfaction first and discounted reward second. Its own estimate is not
# the judge: the verifier checks the policy it returns.

# %%
from toolkit.learner import learn  # noqa: E402

res = learn(prod, rng=np.random.default_rng(1), max_seconds=20)
print(res.summary())
checked = verify_exact(prod, res.policy)
print("learner's estimate on its own graph:", res.graph_satisfaction)
print("the returned policy, verified: sound bounds", [checked.lower, checked.upper])
assert checked.lower >= exact.upper - 1e-9  # at least as good as the hand-written policy

# %% [markdown]
# The explored product graph exports to DOT and GraphML (accepting end components filled):

# %%
from verification.exact import explore  # noqa: E402
from verification.graph import to_dot  # noqa: E402

graph = explore(prod, res.policy.controller(prod))
print(to_dot(graph)[:400], "...")
