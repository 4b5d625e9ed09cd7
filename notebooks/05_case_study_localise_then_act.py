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
# # 5. Case study: localise, then act
#
# A drone must become confident where a moving ground agent is before it enters the goal
# corner, and then enter it: the iLTL paper's motivating kind of constraint, "be confident
# about the hidden state before acting". The whole pipeline on one task: the model, an iLTL
# formula with a nonlinear belief proposition, its LDBA, a policy learned with a small budget,
# exact verification (sound bounds) and Monte Carlo (a sound interval and an estimate), belief
# trajectories, and the trade-off between satisfaction and reward.
#
# Every figure printed is a sound bound or named an estimate. Budgets are iterations, nodes
# and runs, never seconds, so the figures are the same on every run.

# %%
import matplotlib.pyplot as plt
import numpy as np

from automata import parse, translate
from toolkit.domains.localise import hunter_reference, localise, localise_formula
from toolkit.evaluate import discounted_return
from toolkit.learner import learn
from toolkit.pbvi import solve_unconstrained
from toolkit.product import product
from toolkit.simulate import HistoryRecorder, simulate
from verification import verify_exact, verify_montecarlo

# %% [markdown]
# ## The model
# `toolkit.domains.localise` on a 3 x 2 grid: cells `(x, y)` with index `y * 3 + x`, the drone
# starts in the south-west corner `(0, 0)` and knows its own cell; the goal is the north-east
# corner `(2, 1)`, absorbing for the drone (the task ends there). The agent starts anywhere
# (uniform) and moves to a random neighbour with probability 0.2 a step. The drone's sensor
# says `here` with probability 0.9 when the agent is in the drone's cell, names the direction
# with probability 0.7 when it is next door, and gives a false `here` with probability 0.05.
# A step costs 1, entering the goal pays 100, discount 0.95.

# %%
W, H = 3, 2
CELLS = W * H
model = localise(W, H)
print(model)
print("actions:", model.actions, " observations:", model.observations)
print("states d<drone>_a<agent>, e.g.", model.states[:4], "...")


def agent_marginal(B):
    """P(the agent is in cell k), for each belief of B (states are drone * CELLS + agent)."""
    return np.asarray(B).reshape(-1, CELLS, CELLS).sum(axis=1)


def drone_cell(B):
    return np.asarray(B).reshape(-1, CELLS, CELLS).sum(axis=2).argmax(axis=1)


# %% [markdown]
# ## The constraint
# "Do not believe you are in the goal before you are confident where the agent is, and do
# reach the goal." Confidence is the nonlinear proposition `max_k P(a_k) > 0.9`, the largest
# probability of the agent's cells; `a_k` are the model's regions "the agent is in cell k".

# %%
formula = localise_formula(CELLS, threshold=0.9)
phi = parse(formula)
phi

# %%
ldba = translate(phi)
print(repr(ldba))
for q, name in enumerate(ldba.state_names):
    print(f"  state {q}: {name}")

# %% [markdown]
# The LDBA is deterministic here (no epsilon-edges). With `p0 = P(goal) < 0.5`, `p1` the
# confidence and `p2 = P(goal) > 0.5`: state 0 waits for confidence while the goal is not
# believed, state 2 waits for the goal once confident, state 1 accepts for ever. A belief in
# the goal without confidence (`!p0 & !p1`) has no edge out of state 0: no accepting run is
# left. (State 3 reads `p0 & p2`, a letter no belief has: the translator does not know that
# the two relations on `P(goal)` exclude each other.)

# %% tags=["ldba"]
ldba  # shows itself as SVG in Jupyter

# %% [markdown]
# ## A hand-written policy, verified
# `hunter_reference`: fly to the agent's most likely cell and look until the largest
# probability exceeds the threshold plus a margin of 0.02, then fly to the goal. The exact
# verifier explores the belief graph under the policy, most probable nodes first, up to a node
# budget; what it leaves unexplored counts as failing for the lower bound and as satisfying for
# the upper one.

# %%
prod = product(model, ldba)
hunter = hunter_reference(model, threshold=0.9)
hunter_exact = verify_exact(prod, hunter, max_nodes=20_000, compare_max=False)
print(f"hunter: sound bounds on P(satisfy) [{hunter_exact.lower:.6f}, {hunter_exact.upper:.6f}]"
      f" ({hunter_exact.nodes} nodes explored)")

# %% [markdown]
# ## Learning with a small budget
# Five iterations of the learner (model-based, optimistic exploration). `sweeps=5` bounds the
# final value sweeps by a count (500) rather than by the clock, so the policy is the same on a
# slow machine; `max_seconds` is only a safety net.

# %%
res = learn(prod, rng=np.random.default_rng(0), max_iterations=5, max_seconds=120, sweeps=5,
            frontier="accepting")
print(f"learner's estimates on its own belief graph (not bounds): satisfaction "
      f"{res.graph_satisfaction:.6f}, discounted value {res.graph_value:.3f}")
print(f"{res.iterations} iterations, {res.nodes} recorded beliefs, {res.alpha_vectors} alpha "
      f"vectors; converged on its graph: {res.converged}")
policy = res.policy

# %% [markdown]
# ### Exact verification: sound bounds
# The learner's estimate is not the judge. The exact verifier explores the belief graph the
# learned policy reaches (exact Bayes updates, exact observation probabilities) up to 5,000
# nodes.

# %%
exact = verify_exact(prod, policy, max_nodes=5_000, compare_max=False)
print(f"learned policy: sound bounds on P(satisfy) [{exact.lower:.6f}, {exact.upper:.6f}] "
      f"({exact.nodes} nodes explored, frontier {exact.details['frontier']})")
print("  lower and upper are", exact.bounds_kind)
assert exact.lower <= exact.upper

# %% [markdown]
# ### Monte Carlo: a sound interval and an estimate
# 2,000 runs of the true POMDP, hidden agent and all. The interval counts the runs the horizon
# leaves undecided both ways, so it is sound; the estimate judges them by the horizon rule and
# is only an estimate.

# %%
mc = verify_montecarlo(prod, policy, rng=np.random.default_rng(1), runs=2000, horizon=60)
est_lo, est_hi = mc.estimate_interval
print(f"Monte Carlo ({mc.runs} runs of at most {mc.parameters['horizon']} steps): sound bounds "
      f"on P(satisfy) [{mc.lower:.6f}, {mc.upper:.6f}] at 99% confidence")
print(f"  estimate {mc.estimate:.6f}, 99% interval [{est_lo:.6f}, {est_hi:.6f}] "
      f"({mc.estimate_kind}; not a bound)")
print(f"  runs decided exactly: {mc.details['accepted_exactly']} accepted, "
      f"{mc.details['rejected_exactly']} rejected, {mc.undecided} undecided")

# %% [markdown]
# ## Belief trajectories
# Sixteen runs of the learned policy; below, four of them that enter the goal at different
# steps. Top: the drone's confidence `max_k P(a_k)`, with the threshold 0.9; bottom: `P(goal)`.
# The policy looks until it is confident, then flies to the goal (dotted: the step it enters);
# after that the constraint asks nothing more (faint lines), and the belief about the agent,
# watched from the corner only, spreads out again.

# %%
rec = HistoryRecorder()
simulate(prod, policy, np.random.default_rng(5), runs=16, horizon=30, recorder=rec)
goal_states = model.regions["goal"]
entry = {}
for i in range(16):
    entered = np.flatnonzero(rec.trajectory(i).beliefs[:, goal_states].sum(axis=1) > 0.5)
    entry[i] = int(entered[0]) if entered.size else None
print("step at which each run enters the goal:", list(entry.values()))
by_step = {}
for i, t in entry.items():
    if t is not None:
        by_step.setdefault(t, i)  # the first run for each entry step
picked = [by_step[t] for t in sorted(by_step)][-4:]
print("runs shown:", picked)

# %% tags=["belief-trajectories"]
fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
for k, i in enumerate(picked):
    tr, t_in = rec.trajectory(i), entry[i]
    conf = agent_marginal(tr.beliefs).max(axis=1)
    pg = tr.beliefs[:, goal_states].sum(axis=1)
    steps = np.arange(conf.size)
    before = steps <= t_in
    colour = f"C{k}"
    ax1.plot(steps[before], conf[before], "o-", ms=3, color=colour,
             label=f"run {i}: goal at step {t_in}")
    ax1.plot(steps[t_in:], conf[t_in:], "-", color=colour, alpha=0.25)
    ax2.plot(steps[before], pg[before], "o-", ms=3, color=colour)
    ax2.plot(steps[t_in:], pg[t_in:], "-", color=colour, alpha=0.25)
    ax1.axvline(t_in, color=colour, ls=":", lw=1)
ax1.axhline(0.9, color="black", ls="--", lw=1, label="threshold 0.9")
ax1.set(ylabel="max_k P(a_k)", ylim=(0, 1.03), title="learned policy: confident, then the goal")
ax1.legend(fontsize=7, ncol=3, loc="lower right")
ax2.set(xlabel="step", ylabel="P(goal)", ylim=(-0.03, 1.03))
fig.tight_layout()

# %% [markdown]
# The longest of those hunts as pictures of the belief over the agent's cell, up to the step
# the drone enters the goal (its cell is marked with a white square; the goal is the
# top-right cell):

# %% tags=["belief-maps"]
longest = picked[-1]
tr = rec.trajectory(longest)
shown = np.unique(np.linspace(0, entry[longest], 6).round().astype(int))
fig, axes = plt.subplots(1, len(shown), figsize=(2.1 * len(shown), 2.2))
for ax, t in zip(axes, shown, strict=True):
    grid = agent_marginal(tr.beliefs[t])[0].reshape(H, W)
    im = ax.imshow(grid, origin="lower", vmin=0, vmax=1, cmap="magma")
    d = int(drone_cell(tr.beliefs[t])[0])
    ax.scatter([d % W], [d // W], marker="s", s=140, facecolors="none", edgecolors="white",
               linewidths=2)
    ax.set_title(f"t = {t}: {model.actions[tr.actions[t]] if t < tr.actions.size else ''}"
                 f"\nmax {grid.max():.2f}", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
fig.colorbar(im, ax=axes, shrink=0.8, label="P(agent in cell)")
fig.suptitle(f"run {longest}: the belief over the agent's cell, and the drone's next action",
             fontsize=10, y=1.08)

# %% [markdown]
# ## Satisfaction against reward
# Looking costs steps, and steps cost reward: a policy that flies to the goal at once earns
# more and satisfies the constraint less. Six policies on the same task:
#
# * **reward only**: the optimal policy for reward alone (the formula `true`, solved by the
#   point-based solver);
# * **hunter, go at t**: the hand-written hunter that leaves for the goal once its confidence
#   exceeds `t + 0.02`, for `t` from 0.5 to 0.95 (below 0.9 it enters unconfident at times);
# * **learned**: the policy learned above.
#
# For each: the exact sound bounds on `P(satisfy)` (20,000 nodes for the belief policies,
# 5,000 for the learned one) and the discounted reward, estimated from simulated runs of 150
# steps with a 99% interval (normal approximation, widened by what the steps after the horizon
# can change).

# %%
reward_only = solve_unconstrained(model, rng=np.random.default_rng(0), max_iterations=200,
                                  max_seconds=120).policy
candidates = {"reward only": reward_only}
for t in (0.5, 0.7, 0.8, 0.9, 0.95):
    candidates[f"hunter, go at {t}"] = hunter_reference(model, threshold=t)

rows = {}
for k, (name, pol) in enumerate(candidates.items()):
    ex = verify_exact(prod, pol, max_nodes=20_000, compare_max=False)
    rw = discounted_return(prod, pol, rng=np.random.default_rng(100 + k), runs=1000,
                           horizon=150)
    rows[name] = (ex, rw)
rows["learned"] = (exact, discounted_return(prod, policy, rng=np.random.default_rng(99),
                                            runs=300, horizon=150))

print(f"{'policy':18s}  {'P(satisfy): sound bounds':26s}  discounted reward: estimate "
      "[99% interval]")
for name, (ex, rw) in rows.items():
    print(f"{name:18s}  [{ex.lower:.4f}, {ex.upper:.4f}]{'':10s}  {rw.mean:7.2f} "
          f"[{rw.lower:.2f}, {rw.upper:.2f}] ({rw.runs} runs)")

# %% tags=["tradeoff"]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.4),
                               gridspec_kw={"width_ratios": [1, 1.25]})
for i, (name, (ex, rw)) in enumerate(rows.items()):
    colour = {"learned": "tab:red", "reward only": "tab:gray"}.get(
        name, plt.cm.viridis(0.15 + 0.7 * (i - 1) / 4))
    for ax in (ax1, ax2):
        if ax is ax2 and name == "reward only":
            continue
        ax.errorbar(rw.mean, (ex.lower + ex.upper) / 2, yerr=(ex.upper - ex.lower) / 2,
                    xerr=[[rw.mean - rw.lower], [rw.upper - rw.mean]], fmt="none", capsize=3,
                    lw=2, color=colour)
        if ax is ax2 or not name.startswith("hunter"):
            ax.annotate(name, (rw.mean, ex.lower), textcoords="offset points",
                        xytext=(0, -11), ha="center", fontsize=7, color=colour)
ax1.annotate("hunters (zoom on the right)", (70, 0.975), ha="center", fontsize=7)
ax1.set(xlabel="discounted reward (estimate, 99% interval)",
        ylabel="P(satisfy) (exact sound bounds)", ylim=(0.6, 1.03), title="all six policies")
ax2.set(xlabel="discounted reward (estimate, 99% interval)", ylim=(0.945, 1.004),
        title="zoom: the constrained ones")
for ax in (ax1, ax2):
    ax.grid(alpha=0.3)
fig.suptitle("satisfaction against reward: localise, then act (bars: bounds and intervals)")
fig.tight_layout()

# %% [markdown]
# What the picture says, in figures that are sound bounds or named estimates:
#
# * reward alone buys about 6 more reward (estimate) than the learned policy, and loses about
#   0.3 of satisfaction probability (sound bounds);
# * the hunters trace the trade-off: leaving early earns reward and satisfies less; looking
#   longer than the constraint asks costs reward, with no verified gain;
# * the learned policy, from five iterations, satisfies the constraint as surely as the
#   hunters that leave at 0.8 or later (its lower bound is above 0.99) and earns more reward
#   than each of them: it learned where looking pays.
#
# The cell below checks these claims, so that the text cannot drift from the figures.

# %%
learned_ex, learned_rw = rows["learned"]
only_ex, only_rw = rows["reward only"]
assert learned_ex.lower > only_ex.upper  # the constraint is worth satisfaction...
assert only_rw.lower > learned_rw.upper  # ...and costs reward
sure = [name for name, (ex, _) in rows.items() if name.startswith("hunter") and ex.lower >= 0.98]
print("hunters whose sound lower bound is at least 0.98:", sure)
assert learned_ex.lower >= 0.99
assert all(learned_rw.lower > rows[name][1].upper for name in sure)
