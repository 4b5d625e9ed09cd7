"""The Tiger problem (Kaelbling, Littman & Cassandra, 1998).

Source: L. P. Kaelbling, M. L. Littman and A. R. Cassandra, "Planning and acting in partially
observable stochastic domains", *Artificial Intelligence* 101 (1998), and the classic file
``tiger.95.pomdp`` from pomdp.org (Cassandra's collection), which :func:`tiger` with its
default arguments reproduces exactly (same names in the same order).
"""

from __future__ import annotations

import numpy as np

from toolkit.domains._common import check_discount, check_probability, check_real
from toolkit.model import POMDP

STATES = ("tiger-left", "tiger-right")
ACTIONS = ("listen", "open-left", "open-right")
OBSERVATIONS = ("tiger-left", "tiger-right")


def tiger(
    listen_accuracy: float = 0.85,
    discount: float = 0.95,
    listen_cost: float = -1.0,
    open_reward: float = 10.0,
    penalty: float = -100.0,
) -> POMDP:
    """The two-door Tiger POMDP.

    A tiger is behind the left or the right door (states ``tiger-left``, ``tiger-right``,
    initially equally likely). ``listen`` leaves the state unchanged, costs ``listen_cost`` and
    hears the tiger on the correct side with probability ``listen_accuracy``. Opening a door
    (``open-left``, ``open-right``) gives ``penalty`` if the tiger is behind it and
    ``open_reward`` otherwise; the problem then resets: the tiger is placed uniformly at random
    and the observation after opening is uniform (carries no information).

    ``R[a, s]`` is the expected immediate reward; ``Z[a, s', o]`` the probability of hearing
    ``o`` on arriving in ``s'``. The defaults give ``tiger.95.pomdp``.

    Raises :class:`toolkit.errors.ModelError` if ``listen_accuracy`` is not a probability,
    ``discount`` is outside ``(0, 1]`` or a reward is not finite.
    """
    acc = check_probability("listen_accuracy", listen_accuracy)
    gamma = check_discount(discount)
    r_listen = check_real("listen_cost", listen_cost)
    r_open = check_real("open_reward", open_reward)
    r_pen = check_real("penalty", penalty)

    identity = np.eye(2)
    uniform = np.full((2, 2), 0.5)
    T = np.stack([identity, uniform, uniform])
    hear = np.array([[acc, 1.0 - acc], [1.0 - acc, acc]])
    Z = np.stack([hear, uniform, uniform])
    R = np.array(
        [
            [r_listen, r_listen],  # listen
            [r_pen, r_open],  # open-left: tiger-left -> penalty
            [r_open, r_pen],  # open-right: tiger-right -> penalty
        ]
    )
    return POMDP.create(
        STATES,
        ACTIONS,
        OBSERVATIONS,
        T,
        Z,
        R,
        gamma,
        np.full(2, 0.5),
        name="tiger",
    )
