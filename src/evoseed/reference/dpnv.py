"""The DPNV protocol in plain Python: the readable definition the compiled kernel is held equal to.

Nothing here is shared with :mod:`evoseed.envs.physics` or :mod:`evoseed.envs.dpnv` but evoseed's own sin and
cos (:mod:`evoseed.elementary`, run as plain Python) and the readable networks
(:mod:`evoseed.policies.networks`): the constants, Wieland's equations with the cart's friction, the RK4
step, Gruau's fitness and the two tests are written again, straight from the literature (NEAT's
``experiments.cpp``, Gomez's ``CartPole.cpp``; docs/dpnv.md), in the textbook form of each. Every sum keeps
the order of those codes, so the numbers are the kernel's bit for bit (``tests/test_dpnv.py``). It is slow
(about 10^4 steps a second) on purpose.
"""

from __future__ import annotations

from collections import deque

from evoseed.elementary import sincos as _compiled_sincos

sincos = _compiled_sincos.py_func  # the same + - * / as the compiled function, run by the interpreter

# The classic double pole (Wieland 1991, as in Gomez's and Stanley's codes). SI units.
GRAVITY = -9.8
CART_MASS = 1.0
CART_FRICTION = 0.0005
HINGE_FRICTION = 0.000002
LONG_POLE_MASS, LONG_POLE_HALF_LENGTH = 0.1, 0.5
SHORT_POLE_MASS, SHORT_POLE_HALF_LENGTH = 0.01, 0.05
TAU = 0.01  # s, one RK4 step; two per network step
TRACK_EDGE = 2.4
FAILURE_ANGLE = 0.628329


def sgn(v: float) -> float:
    """+1 for v >= 0, else -1 (Gomez's macro)."""
    return 1.0 if v >= 0 else -1.0


def derivatives(state: list[float], force: float) -> list[float]:
    """d/dt of [x, x_dot, theta1, theta1_dot, theta2, theta2_dot] under ``force`` (N), Wieland's equations:
    x_ddot = (F - mu_c sgn(x_dot) + sum_i F~_i) / (M + sum_i m~_i), theta_i_ddot = -3/4 (x_ddot cos theta_i
    + g sin theta_i + mu_p theta_i_dot / (m_i l_i)) / l_i."""
    x, x_dot, t1, t1_dot, t2, t2_dot = state
    sin1, cos1 = sincos(t1)
    sin2, cos2 = sincos(t2)
    accelerations_terms = []
    for m, l, sin_t, cos_t, t_dot in ((LONG_POLE_MASS, LONG_POLE_HALF_LENGTH, sin1, cos1, t1_dot),
                                      (SHORT_POLE_MASS, SHORT_POLE_HALF_LENGTH, sin2, cos2, t2_dot)):
        ml = l * m
        hinge = HINGE_FRICTION * t_dot / ml
        g_sin = GRAVITY * sin_t
        effective_force = (ml * t_dot * t_dot * sin_t) + (0.75 * m * cos_t * (hinge + g_sin))
        effective_mass = m * (1 - (0.75 * cos_t * cos_t))
        accelerations_terms.append((effective_force, effective_mass, hinge, g_sin, cos_t, l))
    (f1, m1, hinge1, gs1, c1, l1), (f2, m2, hinge2, gs2, c2, l2) = accelerations_terms
    x_ddot = (force - CART_FRICTION * sgn(x_dot) + f1 + f2) / (m1 + m2 + CART_MASS)
    t1_ddot = -0.75 * (x_ddot * c1 + gs1 + hinge1) / l1
    t2_ddot = -0.75 * (x_ddot * c2 + gs2 + hinge2) / l2
    return [x_dot, x_ddot, t1_dot, t1_ddot, t2_dot, t2_ddot]


def rk4(state: list[float], force: float, h: float = TAU) -> list[float]:
    """One classic Runge-Kutta step, y + h/6 (k1 + k4 + 2 (k3 + k2)) (Numerical Recipes' ``rk4``, as both
    codes have it)."""
    k1 = derivatives(state, force)
    k2 = derivatives([y + h * 0.5 * k for y, k in zip(state, k1)], force)
    k3 = derivatives([y + h * 0.5 * k for y, k in zip(state, k2)], force)
    k4 = derivatives([y + h * k for y, k in zip(state, k3)], force)
    return [y + h / 6.0 * (a + d + 2.0 * (c + b)) for y, a, b, c, d in zip(state, k1, k2, k3, k4)]


def failed(state: list[float]) -> bool:
    """Off the track or a pole past 36 degrees (a non-finite state fails too)."""
    x, _, t1, _, t2, _ = state
    return not (abs(x) <= TRACK_EDGE and abs(t1) <= FAILURE_ANGLE and abs(t2) <= FAILURE_ANGLE)


def gruau_fitness(balanced: int, last_jiggles) -> float:
    """Gruau et al. (1996): 0.1 t/1000 + 0.9 * 0.75 / (sum of the last 100 jiggles) if t > 100, else
    0.1 t/1000; ``last_jiggles`` oldest first."""
    f1 = 0.1 * (balanced / 1000.0)
    if balanced <= 100:
        return f1
    total = 0.0
    for j in last_jiggles:
        total += j
    return f1 + 0.9 * (0.75 / total)


def trial(network, params, start_state, max_steps: int = 1000) -> tuple[int, float]:
    """One trial of a readable network (evoseed.policies.networks) with ``params``: (balanced, fitness)."""
    network.set_params(params)
    network.reset()
    state = [float(v) for v in start_state]
    jiggles = deque(maxlen=100)
    balanced = 0
    while balanced < max_steps:
        observation = [state[0] / 4.8, state[2] / 0.52, state[4] / 0.52]  # the network takes them as float32
        a = float(network.act(observation)[0])  # the logistic output, float32
        force = (a - 0.5) * 20.0
        for _ in range(2):
            state = rk4(state, force)
        if failed(state):
            break
        jiggles.append(abs(state[0]) + abs(state[1]) + abs(state[2]) + abs(state[3]))
        balanced += 1
    return balanced, gruau_fitness(balanced, jiggles)


def generalisation_grid() -> list[list[float]]:
    """The 625 starts: x, x_dot, theta1, theta1_dot at 0.05, 0.25, 0.5, 0.75, 0.95 of +-2.16 m, +-1.35 m/s,
    +-3.6 degrees, +-8.6 degrees/s (as NEAT writes them: f * 4.32 - 2.16, ...), theta2 = theta2_dot = 0."""
    fractions = (0.05, 0.25, 0.5, 0.75, 0.95)
    return [[a * 4.32 - 2.16, b * 2.70 - 1.35, c * 0.12566304 - 0.06283152, d * 0.30019504 - 0.15009752, 0.0, 0.0]
            for a in fractions for b in fractions for c in fractions for d in fractions]


def generalisation_balanced(network, params, starts=None) -> list[int]:
    """Steps balanced (up to 1,000) from each start (default: all 625)."""
    starts = generalisation_grid() if starts is None else starts
    return [trial(network, params, s, 1000)[0] for s in starts]
