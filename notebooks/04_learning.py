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
# # 4. Learning policies
#
# Without a constraint (the formula `true`) learning is ordinary POMDP solving: the
# point-based solver's alpha vectors, drawn here for Tiger. With a constraint, `learn` (the
# paper's Algorithm 1, corrected) maximises the satisfaction probability first and the
# discounted reward second, on the product belief MDP. Its own figures are estimates on the
# belief graph it sampled; the verifier of notebook 3 is the judge of the policy it returns.
#
# The budgets here are iterations, not seconds, so that every run gives the same policy.

# %%
import matplotlib.pyplot as plt
import numpy as np

from automata import translate
from toolkit.domains import exact_landmark_gridworld, tiger
from toolkit.learner import learn
from toolkit.pbvi import solve_unconstrained
from toolkit.policy import BeliefPolicy
from toolkit.product import product
from verification import verify_exact

# %% [markdown]
# ## Tiger without a constraint: alpha vectors
# The optimal value function of a POMDP is the upper envelope of linear functions of the
# belief, the alpha vectors, each with an action. `solve_unconstrained` (heuristic-search
# point-based value iteration) returns them with sound bounds on the optimal value at `p0`:
# the lower one is `max alpha . p0` (every vector is the value of some conditional plan), the
# upper one comes from the sawtooth over the fast informed bound.

# %%
m = tiger()
sol = solve_unconstrained(m, rng=np.random.default_rng(0), max_seconds=120, precision=1e-3)
print(f"optimal discounted value at p0: sound bounds [{sol.lower:.4f}, {sol.upper:.4f}] "
      f"({'converged' if sol.converged else 'not converged'}, {sol.iterations} trials)")
alphas, actions = sol.policy.alphas, sol.policy.actions
for a, act in zip(alphas, actions, strict=True):
    print(f"  alpha = [{a[0]:8.3f}, {a[1]:8.3f}]  action {m.actions[act]}")

# %% [markdown]
# The learner hands the formula `true` to the same solver, so constrained and unconstrained
# values agree where there is no constraint:

# %%
free = learn(product(m, translate("true")), rng=np.random.default_rng(0), max_seconds=120)
print(f"learn with the formula true: value at p0 {free.graph_value:.4f} "
      "(the solver's lower bound)")
assert abs(free.graph_value - sol.lower) < 1e-3

# %% [markdown]
# Each vector is a line over `P(tiger-left)`; the value function is their upper envelope, and
# the action of the vector on top is the policy's: open the right door when the tiger is
# surely left, listen in the middle.

# %% tags=["alpha-vectors"]
p = np.linspace(0.0, 1.0, 401)
Bline = np.stack([p, 1.0 - p], axis=1)
V = Bline @ alphas.T  # (points, vectors)
top = V.argmax(axis=1)
colours = {"listen": "tab:blue", "open-left": "tab:red", "open-right": "tab:green"}

fig, ax = plt.subplots(figsize=(7.5, 4))
for k, act in enumerate(actions):
    ax.plot(p, V[:, k], color=colours[m.actions[act]], lw=1, ls="--", alpha=0.8)
ax.plot(p, V.max(axis=1), color="black", lw=2.5, label="value function (upper envelope)")
for name, colour in colours.items():
    on_top = np.isin(actions[top], [m.action_index(name)])
    ax.fill_between(p, -110, -95, where=on_top, color=colour, alpha=0.6, step="mid",
                    label=f"{name} is optimal")
ax.set(xlabel="belief P(tiger-left)", ylabel="discounted value", ylim=(-110, 35),
       title=f"Tiger: {len(alphas)} alpha vectors (dashed) and their upper envelope")
ax.legend(fontsize=8, loc="center", bbox_to_anchor=(0.5, 0.42))
fig.tight_layout()

# %% [markdown]
# ## Learning under a constraint
# The grid world of notebook 3: stay out of the hazard in belief (`P(hazard) < 0.5` always)
# and end up believed in the goal. The hand-written policy there verified at 0.885462 (sound
# bounds, equal); the best any policy can do is 0.930477.

# %%
model = exact_landmark_gridworld(3, 3, hazard=((1, 1),), goal=((2, 2),), absorbing=((2, 2),))
prod = product(model, translate("G (P(hazard) < 0.5) & F G (P(goal) > 0.5)"))
east, north, stay = (model.action_index(a) for a in ("east", "north", "stay"))


def along_the_edge(B):
    cell = np.argmax(np.atleast_2d(B), axis=1)
    x, y = cell % 3, cell // 3
    return np.where(x < 2, east, np.where(y < 2, north, stay))


edge = BeliefPolicy(lambda b: int(along_the_edge(b)[0]), batch=along_the_edge)
by_hand = verify_exact(prod, edge)
print(f"hand-written policy: sound bounds on P(satisfy) [{by_hand.lower:.6f}, "
      f"{by_hand.upper:.6f}]")

# %% [markdown]
# `learn` with an iteration budget (`max_seconds` only as a safety net); `frontier="accepting"`
# explores optimistically, `log_every=1` keeps a record of every iteration.

# %%
res = learn(prod, rng=np.random.default_rng(1), max_iterations=200, max_seconds=120,
            frontier="accepting", log_every=1)
print(f"the learner's estimates on its own belief graph (not bounds): satisfaction "
      f"{res.graph_satisfaction:.6f}, discounted value {res.graph_value:.4f}")
print(f"{res.iterations} iterations, {res.nodes} recorded beliefs, {res.alpha_vectors} alpha "
      f"vectors, converged on its graph: {res.converged}")

checked = verify_exact(prod, res.policy)
print(f"the returned policy, verified: sound bounds on P(satisfy) [{checked.lower:.6f}, "
      f"{checked.upper:.6f}]")
print(f"the best over all policies: sound bounds "
      f"[{checked.details['max_over_policies'][0]:.6f}, "
      f"{checked.details['max_over_policies'][1]:.6f}]")
assert checked.lower >= by_hand.upper - 1e-9  # at least as good as the hand-written policy

# %% [markdown]
# The learner's estimates at `(p0, q0)` during the run: optimistic while the graph is open (an
# unexplored belief counts as accepting), then they settle; the verified figure of the final
# policy is the dashed line.

# %% tags=["learning-curve"]
hist = [h for h in res.history if "iteration" in h]
its = np.array([h["iteration"] for h in hist])
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.3))
ax1.plot(its, [h["satisfaction"] for h in hist], "o-", ms=3,
         label="learner's estimate (its graph)")
ax1.axhline(checked.lower, color="black", ls="--", lw=1,
            label="returned policy, verified (sound)")
ax1.set(xlabel="iteration", ylabel="P(satisfy) at (p0, q0)", ylim=(-0.02, 1.05),
        title="satisfaction")
ax1.legend(fontsize=8, loc="lower right")
ax2.plot(its, [h["value"] for h in hist], "o-", ms=3, color="tab:orange")
ax2.set(xlabel="iteration", ylabel="discounted value at (p0, q0)",
        title="reward (learner's estimate)")
ax2_beliefs = ax2.twinx()
ax2_beliefs.plot(its, [h["beliefs"] for h in hist], color="gray", lw=1, ls=":")
ax2_beliefs.set_ylabel("recorded beliefs (dotted)", color="gray")
fig.tight_layout()

# %% [markdown]
# `verification.refine.learn_verified` alternates learning and exact verification in rounds
# and feeds the verifier's counterexamples back to the learner (`iltl solve` does this); its
# budget is in seconds, so it is left out of these notebooks, whose figures must not depend on
# the machine's speed.
