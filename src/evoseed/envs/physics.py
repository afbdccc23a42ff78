"""Double-pole cart physics: constants, equations of motion and the RK4 step, in one place.

The equations are those of Wieland (1991) as evorobotpy's ``lib/dpole.cpp`` writes them
(docs/double_pole.md). The functions are numba-compiled and shared by the Gymnasium-style
environment (:mod:`evoseed.envs.double_pole`) and the compiled rollouts (:mod:`evoseed.rollouts.double_pole`,
:mod:`evoseed.rollouts.lanes`), so the reference path and the fast paths integrate with the very same
code; sin and cos are evoseed's own (:mod:`evoseed.elementary`, docs/elementary.md), so that a SIMD lane
computes the numbers scalar code does.

State layout (float64): ``[x, x_dot, theta1, theta1_dot, theta2, theta2_dot]``.
The physical constants travel as one float64 vector laid out by the ``C_*`` indices below,
which lets the compiled kernel take any variant (ErDpole, the classic short pole) as data.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from evoseed.elementary import sincos

# Indices into the constants vector (see PoleConstants.as_array).
C_CART_MASS = 0
C_POLE1_MASS = 1
C_POLE1_HALF_LENGTH = 2
C_POLE2_MASS = 3
C_POLE2_HALF_LENGTH = 4
C_HINGE_FRICTION = 5
C_GRAVITY = 6
C_FORCE_SCALE = 7
C_TAU = 8
C_SUBSTEPS = 9
C_TRACK_EDGE = 10
C_ANGLE_LIMIT = 11
C_CART_FRICTION = 12
C_ACTION_OFFSET = 13
N_CONSTANTS = 14


@dataclass(frozen=True)
class PoleConstants:
    """Physical constants of a cart with two poles; SI units, evorobotpy's sign for gravity."""

    cart_mass: float = 1.0  # M, kg
    pole1_mass: float = 0.1  # m1, kg
    pole1_half_length: float = 0.5  # l1, m
    pole2_mass: float = 0.05  # m2, kg
    pole2_half_length: float = 0.25  # l2, m
    hinge_friction: float = 0.000002  # mu_p, at both hinges
    gravity: float = -9.8  # m/s^2, this sign convention
    force_scale: float = 10.0  # N per unit of action, F = 10 * a, no clipping
    tau: float = 0.01  # s, one RK4 sub-step
    substeps: int = 2  # RK4 sub-steps per environment step (0.02 s)
    track_edge: float = 2.4  # m, |x| beyond this fails
    angle_limit: float = 0.628329  # rad (36 degrees), |theta_i| beyond this fails
    # Fields added after the first twelve go last, so the C_* indices above keep their meaning.
    cart_friction: float = 0.0  # mu_c, N: F - mu_c sgn(x_dot) in the cart acceleration; ErDpole has none
    action_offset: float = 0.0  # F = force_scale * (a - action_offset); 0.5 for a logistic output in [0, 1]

    def as_array(self) -> np.ndarray:
        """The constants as the float64 vector the compiled functions take."""
        return np.array(astuple(self), dtype=np.float64)


#: evorobotpy's ErDpole: long pole 1 m / 0.1 kg, short pole 0.5 m / 0.05 kg.
ERDPOLE = PoleConstants()
#: The classic benchmark of the literature (Wieland 1991; NEAT, ESP, CoSyNE): short pole 0.1 m / 0.01 kg.
CLASSIC = PoleConstants(pole2_mass=0.01, pole2_half_length=0.05)
#: The classic benchmark as Gomez's ESP code (CartPole.cpp) and Stanley's NEAT code (experiments.cpp) run
#: it, for the DPNV protocol (:mod:`evoseed.envs.dpnv`, docs/dpnv.md): cart friction 0.0005 (ESP's code;
#: NEAT's declares it but leaves it out), F = (a - 0.5) * 20 N for a logistic output a in [0, 1].
DPNV = PoleConstants(pole2_mass=0.01, pole2_half_length=0.05, cart_friction=0.0005, force_scale=20.0,
                     action_offset=0.5)


@njit(cache=True, error_model="numpy", inline="always")
def cart_force(constants, force, x_dot):
    """The force on the cart net of its friction: F - mu_c sgn(x_dot), sgn(0) = +1 (Wieland 1991's cart
    friction term, written as Gomez's CartPole.cpp has it).

    With mu_c = 0 the force comes back untouched (a select, not F - 0 * sgn), so ErDpole's numbers do not
    change in a single bit, not even the sign of a zero.
    """
    mu_c = constants[C_CART_FRICTION]
    sign = 1.0 if x_dot >= 0.0 else -1.0
    return force - mu_c * sign if mu_c != 0.0 else force


@njit(cache=True, error_model="numpy", inline="always")
def accelerations(constants, force, theta1, theta1_dot, theta2, theta2_dot):
    """(x_ddot, theta1_ddot, theta2_ddot) for a force held constant (Wieland's equations).

    ``force`` is the force on the cart net of the cart's friction (:func:`cart_force`).

    Written term for term as evorobotpy's ``dpole.cpp`` so the rounding is the same.
    """
    mass_cart = constants[C_CART_MASS]
    m1 = constants[C_POLE1_MASS]
    l1 = constants[C_POLE1_HALF_LENGTH]
    m2 = constants[C_POLE2_MASS]
    l2 = constants[C_POLE2_HALF_LENGTH]
    mup = constants[C_HINGE_FRICTION]
    gravity = constants[C_GRAVITY]

    sin1, cos1 = sincos(theta1)
    gsin1 = gravity * sin1
    sin2, cos2 = sincos(theta2)
    gsin2 = gravity * sin2

    ml1 = l1 * m1
    ml2 = l2 * m2
    friction1 = mup * theta1_dot / ml1
    friction2 = mup * theta2_dot / ml2
    effective_force1 = (ml1 * theta1_dot * theta1_dot * sin1) + (0.75 * m1 * cos1 * (friction1 + gsin1))
    effective_force2 = (ml2 * theta2_dot * theta2_dot * sin2) + (0.75 * m2 * cos2 * (friction2 + gsin2))
    effective_mass1 = m1 * (1 - (0.75 * cos1 * cos1))
    effective_mass2 = m2 * (1 - (0.75 * cos2 * cos2))

    x_acc = (force + effective_force1 + effective_force2) / (effective_mass1 + effective_mass2 + mass_cart)
    theta1_acc = -0.75 * (x_acc * cos1 + gsin1 + friction1) / l1
    theta2_acc = -0.75 * (x_acc * cos2 + gsin2 + friction2) / l2
    return x_acc, theta1_acc, theta2_acc


@njit(cache=True, error_model="numpy")
def derivatives(constants, force, state, out):
    """Write d(state)/dt into ``out`` (the right-hand side, for independent integrators)."""
    a0, a1, a2 = accelerations(constants, cart_force(constants, force, state[1]), state[2], state[3], state[4],
                               state[5])
    out[0] = state[1]
    out[1] = a0
    out[2] = state[3]
    out[3] = a1
    out[4] = state[5]
    out[5] = a2


class PoleState(NamedTuple):
    """The six state variables as scalars (a state vector's entries 0 .. 5), what :func:`rk4_substep` takes
    and returns."""
    x: float
    x_dot: float
    theta1: float
    theta1_dot: float
    theta2: float
    theta2_dot: float


@njit(cache=True, error_model="numpy", inline="always")
def rk4_substep(constants, force, tau, y):
    """One classic RK4 step of length tau on the six state variables ``y`` (:class:`PoleState`); returns the
    new six (a :class:`PoleState`).

    The position derivatives are the velocities, so only the accelerations are evaluated;
    stage sums are formed in evorobotpy's order: y + tau/6 * (k1 + k4 + 2 * (k3 + k2)).
    """
    x, xd, t1, t1d, t2, t2d = y
    half = tau * 0.5
    sixth = tau / 6.0
    # k1
    k1a, k1b, k1c = accelerations(constants, cart_force(constants, force, xd), t1, t1d, t2, t2d)
    # k2 at y + half * k1
    y0, y1, y2, y3, y4, y5 = x + half * xd, xd + half * k1a, t1 + half * t1d, t1d + half * k1b, t2 + half * t2d, t2d + half * k1c
    k2a, k2b, k2c = accelerations(constants, cart_force(constants, force, y1), y2, y3, y4, y5)
    k2v0, k2v1, k2v2 = y1, y3, y5
    # k3 at y + half * k2
    y0, y1, y2, y3, y4, y5 = x + half * k2v0, xd + half * k2a, t1 + half * k2v1, t1d + half * k2b, t2 + half * k2v2, t2d + half * k2c
    k3a, k3b, k3c = accelerations(constants, cart_force(constants, force, y1), y2, y3, y4, y5)
    k3v0, k3v1, k3v2 = y1, y3, y5
    # k4 at y + tau * k3
    y0, y1, y2, y3, y4, y5 = x + tau * k3v0, xd + tau * k3a, t1 + tau * k3v1, t1d + tau * k3b, t2 + tau * k3v2, t2d + tau * k3c
    k4a, k4b, k4c = accelerations(constants, cart_force(constants, force, y1), y2, y3, y4, y5)
    k4v0, k4v1, k4v2 = y1, y3, y5
    return PoleState(
        x + sixth * (xd + k4v0 + 2.0 * (k3v0 + k2v0)),
        xd + sixth * (k1a + k4a + 2.0 * (k3a + k2a)),
        t1 + sixth * (t1d + k4v1 + 2.0 * (k3v1 + k2v1)),
        t1d + sixth * (k1b + k4b + 2.0 * (k3b + k2b)),
        t2 + sixth * (t2d + k4v2 + 2.0 * (k3v2 + k2v2)),
        t2d + sixth * (k1c + k4c + 2.0 * (k3c + k2c)),
    )


@njit(cache=True, error_model="numpy", inline="always")
def step_state(constants, action, state):
    """One environment step: ``substeps`` RK4 sub-steps with F = force_scale * (action - action_offset) held.

    ``action`` is the float32 network output as a float64 value; ``state`` is updated in place. With
    ``action_offset`` 0 (ErDpole) a - 0 is a exactly, so F = 10 a bit for bit.
    """
    force = (action - constants[C_ACTION_OFFSET]) * constants[C_FORCE_SCALE]
    tau = constants[C_TAU]
    y = PoleState(state[0], state[1], state[2], state[3], state[4], state[5])
    for _ in range(int(constants[C_SUBSTEPS])):
        y = rk4_substep(constants, force, tau, y)
    state[0], state[1], state[2], state[3], state[4], state[5] = y


@njit(cache=True, error_model="numpy", inline="always")
def outside(constants, x, theta1, theta2):
    """True when the cart left the track or a pole fell past the angle limit.

    Written as "not inside" so that a non-finite state (a diverging policy's huge force) counts
    as a failure; evorobotpy's "outside" tests would let a NaN state balance forever.
    """
    edge = constants[C_TRACK_EDGE]
    limit = constants[C_ANGLE_LIMIT]
    inside = (-edge <= x <= edge) and (-limit <= theta1 <= limit) and (-limit <= theta2 <= limit)
    return not inside


@njit(cache=True, error_model="numpy")
def failed(constants, state):
    """:func:`outside` for a state vector."""
    return outside(constants, state[0], state[2], state[4])


# Observation: positions scaled as evorobotpy does; velocities (classic variant) scaled as in
# the neuroevolution literature (Gomez et al. 2008, CoSyNE).
OBS_SCALE_NO_VELOCITIES = np.array([4.8, 0.52, 0.52])
OBS_INDEX_NO_VELOCITIES = np.array([0, 2, 4])
OBS_SCALE_VELOCITIES = np.array([4.8, 2.0, 0.52, 2.0, 0.52, 2.0])
OBS_INDEX_VELOCITIES = np.array([0, 1, 2, 3, 4, 5])


def observation_layout(velocities: bool) -> tuple[np.ndarray, np.ndarray]:
    """(state indices, scales) of the observation, with or without the velocities."""
    if velocities:
        return OBS_INDEX_VELOCITIES, OBS_SCALE_VELOCITIES
    return OBS_INDEX_NO_VELOCITIES, OBS_SCALE_NO_VELOCITIES


@njit(cache=True, error_model="numpy", inline="always")
def observed(value, scale):
    """One observed value: the float32 of state / scale."""
    return np.float32(value / scale)


@njit(cache=True, error_model="numpy")
def observe(state, obs_index, obs_scale, out):
    """Write the float32 observation state[idx] / scale into ``out``."""
    for j in range(obs_index.shape[0]):
        out[j] = observed(state[obs_index[j]], obs_scale[j])


#: Half-widths of the uniform initial-state distribution (Pagliuca, Milano and Nolfi 2018).
INITIAL_STATE_RANGE = np.array([1.944, 1.215, 0.10472, 0.135088, 0.10472, 0.135088])


def sample_initial_states(rng: np.random.Generator, episodes: int) -> np.ndarray:
    """Initial states (episodes, 6), each variable uniform in +-INITIAL_STATE_RANGE."""
    return rng.uniform(-INITIAL_STATE_RANGE, INITIAL_STATE_RANGE, size=(episodes, 6))
