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
# # 1. POMDP models and beliefs
#
# The first layer of iltl: a POMDP model, the Bayes filter that turns actions and
# observations into beliefs (the paper's eq. "belief update"), and seeded simulation.
#
# The sources of these notebooks are the jupytext scripts `notebooks/NN_*.py`;
# `python notebooks/build.py OUTDIR` writes them, executed, as `.ipynb` files (the test
# suite does the same). All randomness comes from seeded `numpy.random.Generator`s, so every
# figure is the same on every run.

# %%
import matplotlib.pyplot as plt
import numpy as np

from toolkit import belief, format_pomdp, parse_pomdp
from toolkit.domains import gridworld, tiger
from toolkit.simulate import HistoryRecorder, Simulator, rollout, simulate

# %% [markdown]
# ## The Tiger problem
# Two doors, a tiger behind one. Listening costs 1 and is right 85% of the time; opening the
# door with the tiger costs 100, the other one pays 10, and both start the problem again.

# %%
m = tiger()
print(m)
print("states:", m.states, "actions:", m.actions, "observations:", m.observations)
print("Z[listen] (rows: the state after the step, columns: observations) =\n",
      m.Z[m.action_index("listen")])

# %% [markdown]
# The belief is a distribution over the hidden states. Listening twice and hearing the tiger
# on the left both times:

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
print("probabilities (one row per belief, one column per observation):\n", succ.probabilities)
print("beliefs after hearing left:\n", succ.beliefs[:, 0])

# %% [markdown]
# ### Belief trajectories
# A listener that never opens a door: the simulator draws the hidden state from `p0` and the
# observations from the model; the policy sees only the belief. Each run's belief
# `P(tiger-left)` moves by a fixed step in log-odds at each observation, towards the truth on
# average.

# %%
def always_listen(_b):
    return "listen"


rng = np.random.default_rng(0)
rec = HistoryRecorder()
simulate(m, always_listen, rng, runs=8, horizon=12, recorder=rec)
left = m.states.index("tiger-left")

fig, ax = plt.subplots(figsize=(7, 3.5))
for run in range(8):
    traj = rec.trajectory(run)
    truth = m.states[int(traj.states[0])]
    ax.plot(traj.beliefs[:, left], marker="o", ms=3,
            color="tab:red" if truth == "tiger-left" else "tab:blue", alpha=0.7)
ax.plot([], [], color="tab:red", label="tiger behind the left door")
ax.plot([], [], color="tab:blue", label="tiger behind the right door")
ax.set(xlabel="listens", ylabel="belief P(tiger-left)", ylim=(-0.02, 1.02),
       title="Tiger: eight runs of the Bayes filter")
ax.legend(loc="center right", fontsize=8)
fig.tight_layout()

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
# and of the goal high. Regions are named sets of states; `P(region)` of a belief is the sum
# of its entries over the region.

# %%
g = gridworld()
hazard, goal = list(g.region("hazard")), list(g.region("goal"))
print(g)
print("hazard cells:", hazard, " goal cells:", goal)


def north_then_east(b):
    """North until the believed row is the top one, then east."""
    return "north" if b @ np.arange(16) // 4 < 3 else "east"


rng = np.random.default_rng(0)  # all randomness comes from a Generator passed in
traj = rollout(g, north_then_east, 10, rng)
for t, bt in enumerate(traj.beliefs):
    print(f"t={t:2d}  P(hazard)={bt[hazard].sum():.3f}  P(goal)={bt[goal].sum():.3f}")

# %% [markdown]
# The belief of one run as pictures: the probability of each cell of the 4 x 4 grid (row 0 at
# the bottom) after each step. The belief spreads out where moves slip and the sensor is
# vague, and concentrates again where an observation is telling.

# %%
steps = [0, 2, 4, 6, 8, 10]
fig, axes = plt.subplots(1, len(steps), figsize=(11, 2.3))
for ax, t in zip(axes, steps, strict=True):
    im = ax.imshow(traj.beliefs[t].reshape(4, 4), origin="lower", vmin=0, vmax=1,
                   cmap="viridis")
    ax.set_title(f"t = {t}", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
fig.colorbar(im, ax=axes, shrink=0.8, label="belief")
fig.suptitle("grid world: the belief over the cells along one run", fontsize=10)

# %% [markdown]
# Eight runs of the same policy, the two quantities the paper's constraint talks about:

# %%
rec = HistoryRecorder()
simulate(g, north_then_east, np.random.default_rng(1), runs=8, horizon=15, recorder=rec)
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.2), sharex=True)
for run in range(8):
    B_run = rec.trajectory(run).beliefs
    ax1.plot(B_run[:, hazard].sum(axis=1), alpha=0.7)
    ax2.plot(B_run[:, goal].sum(axis=1), alpha=0.7)
ax1.set(xlabel="step", ylabel="P(hazard)", title="belief in the hazard", ylim=(-0.02, 1.02))
ax2.set(xlabel="step", ylabel="P(goal)", title="belief in the goal", ylim=(-0.02, 1.02))
fig.tight_layout()

# %% [markdown]
# Many runs at once with the batched simulator (hidden states only, no beliefs):

# %%
sim = Simulator(g)
rng = np.random.default_rng(2)
s = sim.initial_states(10_000, rng)
for _ in range(6):
    s = sim.step(s, "north", rng).state
rows = np.bincount(s // 4, minlength=4) / s.size
print("share of 10,000 runs in each row after 6 steps north:", rows)
