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
# # POMDP models and beliefs
#
# This notebook walks through the first layer of iltl: a POMDP model, the Bayes filter that
# turns observations into beliefs (the paper's eq. "belief update"), and seeded simulation.
# Open it with `jupytext --to notebook notebooks/01_models_and_beliefs.py`, or run it as a
# script; the test suite executes it.

# %%
import numpy as np

from toolkit import belief, format_pomdp, parse_pomdp
from toolkit.domains import gridworld, tiger
from toolkit.simulate import Simulator, rollout

# %% [markdown]
# ## The Tiger problem
# Two doors, a tiger behind one. Listening costs 1 and is right 85% of the time.

# %%
m = tiger()
print(m)
print("states:", m.states, "actions:", m.actions)
print("Z[listen] =\n", m.Z[m.action_index("listen")])

# %% [markdown]
# Listening twice and hearing the tiger on the left both times:

# %%
b = m.p0
for _ in range(2):
    b = belief.update(m, b, "listen", "tiger-left")
    print(np.round(b, 4))
print("P(o | b, listen) =", belief.observation_probabilities(m, b, "listen"))

# %% [markdown]
# All observation successors of a batch of beliefs in one call (no Python loop):

# %%
B = np.array([[0.5, 0.5], [0.9, 0.1], [0.2, 0.8]])
succ = belief.successors(m, B, "listen")
print("probabilities:\n", succ.probabilities)
print("beliefs after hearing left:\n", succ.beliefs[:, 0])

# %% [markdown]
# ## Files
# Models read and write Cassandra's `.pomdp` format; writing and reading back is exact.

# %%
text = format_pomdp(m)
print(text[:400])
assert parse_pomdp(text).allclose(m, atol=0.0)

# %% [markdown]
# ## A grid world with a hazard and a goal
# The paper's setting: a robot that should keep the believed probability of the hazard low
# and of the goal high. Regions are named sets of states.

# %%
g = gridworld()
hazard, goal = list(g.region("hazard")), list(g.region("goal"))
rng = np.random.default_rng(0)  # all randomness comes from a Generator passed in
traj = rollout(g, lambda b: "north" if b @ np.arange(16) // 4 < 3 else "east", 10, rng)
for t, bt in enumerate(traj.beliefs):
    print(f"t={t:2d}  P(hazard)={bt[hazard].sum():.3f}  P(goal)={bt[goal].sum():.3f}")

# %% [markdown]
# Many runs at once with the batched simulator:

# %%
sim = Simulator(g)
s = sim.initial_states(10_000, rng)
for _ in range(6):
    s = sim.step(s, "north", rng).state
rows = np.bincount(s // 4, minlength=4) / s.size
print("fraction of runs in each row after 6 steps north:", rows)
