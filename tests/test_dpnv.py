"""The classic double pole without velocities (DPNV): physics, Gruau's fitness, the tests of a solution, the
benchmark command.

The compiled protocol (:mod:`evoseed.rollouts.dpnv`, the rules in :mod:`evoseed.envs.dpnv`) is held equal, bit for bit, to the plain-Python one
(:mod:`evoseed.reference.dpnv`, its own physics and fitness; both use evoseed's own sin and cos, so
no libm difference can come in). The physics is checked against numbers worked out by hand and against an
RK4 written here with libm (to 1e-12). ``tests/data/dpnv_solution.npy`` is a network that
``evoseed bench dpnv --algo openai-es --runs 1 --seed 2`` found (4,420 evaluations): both paths must
find it balances 100,000 steps, and agree on its generalisation trials.
"""

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from evoseed.bench import dpnv as bench_dpnv
from evoseed.bench.dpnv import make_network, run_once
from evoseed.cli import main
from evoseed.reference import dpnv as reference
from evoseed.envs import physics
from evoseed.envs.dpnv import LONG_TEST_STEPS, START_STATE, TRIAL_STEPS, generalisation_starts, gruau_fitness
from evoseed.rollouts.dpnv import DPNV

SOLUTION = np.load(Path(__file__).parent / "data" / "dpnv_solution.npy")
DPNV_CONSTANTS = physics.DPNV.as_array()


@pytest.fixture(scope="module")
def task():
    return DPNV(make_network())


# -- physics ---------------------------------------------------------------------------------------

def test_cart_friction_at_rest_by_hand():
    """All at rest, no force: only the cart's friction acts, -mu_c sgn(0) = -0.0005 N (sgn(0) = +1), on
    M + m1/4 + m2/4 = 1.0275 kg (m~_i = m_i (1 - 3/4 cos^2 0)); theta_i_ddot = -3/4 x_ddot / l_i."""
    out = np.empty(6)
    physics.derivatives(DPNV_CONSTANTS, 0.0, np.zeros(6), out)
    x_ddot = -0.0005 / 1.0275
    assert out[1] == pytest.approx(x_ddot, rel=1e-15)
    assert out[3] == pytest.approx(-0.75 * x_ddot / 0.5, rel=1e-15)
    assert out[5] == pytest.approx(-0.75 * x_ddot / 0.05, rel=1e-15)
    moving_left = np.array([0.0, -0.1, 0.0, 0.0, 0.0, 0.0])
    physics.derivatives(DPNV_CONSTANTS, 0.0, moving_left, out)
    assert out[1] == pytest.approx(+0.0005 / 1.0275, rel=1e-15)


def test_friction_constants_leave_erdpole_alone():
    """With cart friction and offset 0 (ErDpole, CLASSIC), a step is F = 10 a, no friction: ErDpole's check
    values (docs/double_pole.md section 9) from rest with a = +1."""
    assert physics.ERDPOLE.cart_friction == 0.0 and physics.ERDPOLE.action_offset == 0.0
    s = np.zeros(6)
    physics.step_state(physics.ERDPOLE.as_array(), 1.0, s)
    assert (round(s[1], 8), round(s[3], 8), round(s[5], 8)) == (0.19279816, -0.28948028, -0.57952388)


def _wieland_libm(state, force):
    """Wieland's equations with cart friction, written here with libm's sin and cos."""
    x, xd, t1, t1d, t2, t2d = state
    g, M, muc, mup = -9.8, 1.0, 0.0005, 0.000002
    poles = ((0.1, 0.5, t1, t1d), (0.01, 0.05, t2, t2d))
    f_tilde = sum(m * l * td ** 2 * math.sin(t) + 0.75 * m * math.cos(t) * (mup * td / (m * l) + g * math.sin(t))
                  for m, l, t, td in poles)
    m_tilde = sum(m * (1 - 0.75 * math.cos(t) ** 2) for m, l, t, td in poles)
    x_ddot = (force - muc * (1.0 if xd >= 0 else -1.0) + f_tilde) / (M + m_tilde)
    t_ddot = [-0.75 * (x_ddot * math.cos(t) + g * math.sin(t) + mup * td / (m * l)) / l for m, l, t, td in poles]
    return np.array([xd, x_ddot, t1d, t_ddot[0], t2d, t_ddot[1]])


def _rk4_libm(state, force, h):
    k1 = _wieland_libm(state, force)
    k2 = _wieland_libm(state + h / 2 * k1, force)
    k3 = _wieland_libm(state + h / 2 * k2, force)
    k4 = _wieland_libm(state + h * k3, force)
    return state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("action", [0.0, 0.3, 0.5, 0.9, 1.0])
def test_one_step_against_an_independent_rk4(action):
    """One network step (two RK4 steps of 0.01 s, F = (a - 0.5) * 20) from the start state, against the
    test's own integrator on libm's sin and cos: equal to 1e-12 (the two sin/cos differ by an ulp or so)."""
    s = START_STATE.copy()
    physics.step_state(DPNV_CONSTANTS, action, s)
    expected = START_STATE.copy()
    for _ in range(2):
        expected = _rk4_libm(expected, (action - 0.5) * 20.0, 0.01)
    assert np.allclose(s, expected, rtol=1e-12, atol=1e-15)
    assert np.array_equal(s, reference.rk4(reference.rk4(list(START_STATE), (action - 0.5) * 20.0),
                                           (action - 0.5) * 20.0))


# -- Gruau's fitness -------------------------------------------------------------------------------

def test_gruau_fitness_on_constructed_trajectories():
    """F = 0.1 t/1000 + 0.9 * 0.75 / J for t > 100 (J over the last 100 balanced steps), else 0.1 t/1000."""
    ring = np.zeros(100)
    ring[:] = 0.01  # J = 1: F = 0.1 + 0.675
    assert gruau_fitness(1000, ring) == pytest.approx(0.775, rel=1e-14)
    assert reference.gruau_fitness(1000, list(ring)) == pytest.approx(0.775, rel=1e-14)
    assert gruau_fitness(100, ring) == 0.1 * (100 / 1000.0)  # t = 100 is not > 100
    assert gruau_fitness(37, ring) == pytest.approx(0.0037)
    # t = 250: the kernel's ring holds step s at (s - 1) % 100; the last 100 are steps 151..250
    jiggle_of_step = {s: 0.001 * s for s in range(1, 251)}
    for s, j in jiggle_of_step.items():
        ring[(s - 1) % 100] = j
    window = sum(0.001 * s for s in range(151, 251))  # 20.05
    assert gruau_fitness(250, ring) == pytest.approx(0.1 * 0.25 + 0.9 * 0.75 / window, rel=1e-13)
    assert gruau_fitness(250, ring) == reference.gruau_fitness(250, [jiggle_of_step[s] for s in range(151, 251)])


# -- the kernel against the plain-Python reference ----------------------------------------------------

def test_kernel_equals_reference_over_whole_trials(task):
    """Random networks and perturbed solutions (trials from a few steps to all 1,000): the same steps
    and the same fitness, bit for bit, from the start and from generalisation starts."""
    rng = np.random.default_rng(14)
    net = make_network()
    genotypes = [rng.normal(0, 1, net.nparams) for _ in range(3)]
    genotypes += [SOLUTION + rng.normal(0, s, net.nparams) for s in (0.0, 0.02, 0.1, 0.3)]
    balanced, fitness = task.fitness(np.array(genotypes))
    lengths = set()
    for g, b, f in zip(genotypes, balanced, fitness):
        assert (b, f) == reference.trial(net, g, START_STATE, TRIAL_STEPS)
        lengths.add(int(b))
    assert min(lengths) < 50 and max(lengths) == TRIAL_STEPS  # short and whole trials were compared
    starts = generalisation_starts()[[0, 312, 624]]
    balanced_ks, fitness_ks = task.trials(np.array(genotypes[3:5]), starts, TRIAL_STEPS)
    for k in range(2):
        for s in range(3):
            expected = reference.trial(net, genotypes[3 + k], starts[s], TRIAL_STEPS)
            assert (balanced_ks[k, s], fitness_ks[k, s]) == expected


def test_generalisation_grid_by_hand():
    """625 starts; x at 0.05 .. 0.95 of +-2.16 m is -1.944, -1.08, 0, 1.08, 1.944; theta2 = theta2_dot = 0."""
    grid = generalisation_starts()
    assert grid.shape == (625, 6) and np.array_equal(grid, np.array(reference.generalisation_grid()))
    assert np.allclose(sorted(set(grid[:, 0])), [-1.944, -1.08, 0.0, 1.08, 1.944], atol=1e-15)
    assert np.allclose(sorted(set(grid[:, 1])), [-1.215, -0.675, 0.0, 0.675, 1.215], atol=1e-15)
    assert np.allclose(grid[0, 2:4], [-0.9 * math.radians(3.6), -0.9 * math.radians(8.6)], rtol=1e-5)
    assert not grid[:, 4:].any()


def test_protocol_check_on_a_solution(task):
    """The saved solution balances 100,000 steps by the kernel and by the plain-Python reference (about
    20 s in Python), and both agree on every sampled generalisation trial (a sample of 25 of the 625 starts:
    all 625 in Python take a minute more; docs/dpnv.md reports that full check)."""
    net = make_network()
    assert task.long_test(SOLUTION) == LONG_TEST_STEPS
    check = task.check_solution(SOLUTION)
    assert check.solved and check.generalisation == 260
    start = time.perf_counter()
    assert reference.trial(net, SOLUTION, START_STATE, LONG_TEST_STEPS)[0] == LONG_TEST_STEPS
    assert time.perf_counter() - start < 60
    kernel_steps = task.generalisation_balanced(SOLUTION)
    sample = list(range(0, 625, 26))  # 25 starts, passes and failures among them
    reference_steps = reference.generalisation_balanced(net, SOLUTION, [generalisation_starts()[i] for i in sample])
    assert list(kernel_steps[sample]) == reference_steps
    assert 0 < sum(s == TRIAL_STEPS for s in reference_steps) < len(sample)


# -- the driver and the command --------------------------------------------------------------------

def test_driver_counts_whole_generations_within_the_budget():
    """20 candidates a generation (10 pairs): a budget of 45 allows 2 generations, 40 evaluations."""
    result = run_once("openai-es", 1, 45)
    assert (result.solved, result.evaluations, result.generations) == (False, 40, 2)


class _Repeating:
    """A stub strategy: asks the same two candidates (rows of ``rows``, in turn) every generation."""

    def __init__(self, rows):
        self.rows, self.generation = rows, 0

    def ask(self):
        row = self.rows[self.generation % len(self.rows)]
        return np.array([row, row])

    def tell(self, fitness):
        self.generation += 1


@pytest.mark.parametrize("rows, expected_checks", [([SOLUTION], 1), ([SOLUTION, SOLUTION * 1.001], 2)])
def test_a_champion_met_again_is_not_tested_again(monkeypatch, rows, expected_checks):
    """The success tests cost up to 0.45 s a champion (SSS meets its surviving parent as champion generation
    after generation): a genotype already tested keeps its outcome. Made unsolvable by a stub verdict,
    10 generations of 2 candidates test each distinct champion once."""
    calls = []

    def stub_decide(self, params_n):
        calls.append(np.array(params_n))
        return False, -1

    monkeypatch.setattr(bench_dpnv.SuccessTest, "decide", stub_decide)
    monkeypatch.setitem(bench_dpnv.STRATEGIES, "stub",
                        bench_dpnv.StrategyEntry(lambda x0, seed: _Repeating(rows), {}))
    result = run_once("stub", 1, 20)
    assert (result.solved, result.evaluations, result.generations) == (False, 20, 10)
    assert len(calls) == expected_checks


def test_generalisation_until_gives_the_full_tests_counts(task):
    """Starts taken in any order and stopped at the k-th failure: each start run has the full test's count,
    the last one run is the k-th failure, the others are -1; with no stop, all 625 and the saved
    solution's 260 (docs/dpnv.md section 5)."""
    full = task.generalisation_balanced(SOLUTION)
    everything = task.generalisation_until(SOLUTION, np.arange(625), 626)
    assert np.array_equal(everything, full) and np.sum(everything == TRIAL_STEPS) == 260
    order = np.random.default_rng(3).permutation(625)
    for k in (1, 50, 365):
        part = task.generalisation_until(SOLUTION, order, k)
        ran = part >= 0
        assert np.array_equal(part[ran], full[ran]) and np.sum(part[ran] < TRIAL_STEPS) == k
        n_run = int(ran.sum())
        assert ran[order[:n_run]].all() and not ran[order[n_run:]].any()
        assert part[order[n_run - 1]] < TRIAL_STEPS
    assert task.balances(SOLUTION, 5000) == 5000


def _perturbed_networks(scales=(0.003, 0.03), count=6):
    """The saved solution perturbed: at 0.003 all solve (generalisation 234-278), at 0.03 one fails the long
    test, some generalise to 86-190 starts, one to 313."""
    rng = np.random.default_rng(7)
    return [SOLUTION + scale * rng.standard_normal(SOLUTION.shape) for scale in scales for _ in range(count)]


@pytest.mark.parametrize("prefix", [bench_dpnv.LONG_TEST_PREFIX, TRIAL_STEPS])
def test_success_test_agrees_with_the_full_tests(task, prefix):
    """SuccessTest, one instance carried over 13 networks (so its order of starts is learned), gives
    check_solution's verdict and a solution's generalisation count, for both verdicts and both ways to fail;
    a prefix of 1,000 makes every network take its step 2 and 3."""
    networks = [SOLUTION, *_perturbed_networks()]
    expected = []
    for params in networks:
        check = task.check_solution(params)
        expected.append((check.solved, check.generalisation if check.solved else -1))
    passes_long_test = [task.long_test(params) == LONG_TEST_STEPS for params in networks]
    cases = {(long, solved) for long, (solved, _) in zip(passes_long_test, expected)}
    assert cases == {(True, True), (True, False), (False, False)}  # solved, fails generalisation, fails long
    success_test = bench_dpnv.SuccessTest(task, prefix)
    assert [success_test(params) for params in networks] == expected
    assert expected[0] == (True, 260)


def test_run_outcomes_are_those_of_the_full_tests(monkeypatch):
    """Whole runs with SuccessTest and with the full tests (check_solution, every time) end alike: CMA-ES
    seed 1003 solves after 5,792 evaluations with generalisation 278 (docs/dpnv.md section 4b, measured
    before SuccessTest existed), and seed 1009 does not within 4,000 (its champions fail the long test
    from 1,776 evaluations on, and from 3,440 pass it but generalise to fewer than 200 starts)."""
    fast = [run_once("cmaes", seed, budget) for seed, budget in ((1003, 6000), (1009, 4000))]

    class FullTests:
        def __init__(self, task):
            self.task = task

        def __call__(self, params_n):
            check = self.task.check_solution(params_n)
            return check.solved, check.generalisation if check.solved else -1

    monkeypatch.setattr(bench_dpnv, "SuccessTest", FullTests)
    full = [run_once("cmaes", seed, budget) for seed, budget in ((1003, 6000), (1009, 4000))]
    fields = [(r.solved, r.evaluations, r.generations, r.generalisation, r.solution) for r in fast]
    assert fields == [(r.solved, r.evaluations, r.generations, r.generalisation, r.solution) for r in full]
    # CMA-ES's trajectory depends on the machine's numpy SIMD and BLAS code (its eigendecomposition, exp): on the
    # AVX-512 VM of docs/dpnv.md section 4b seed 1003 solves after 5,792 evaluations and 1009 not within 4,000; on
    # the AVX2 VM of 18 December 2026 (commit 979dfe5 as well) 1003 not within 6,000 and 1009 after 3,088. Either
    # known pair of outcomes (each one solved run, one not), nothing else
    assert (fields[0][:4], fields[1][:2]) in (((True, 5792, 362, 278), (False, 4000)),
                                              ((False, 6000, 375, -1), (True, 3088)))


def test_population_strategies_run_on_dpnv():
    """Each registry entry runs through the driver: whole generations of lambda within the budget."""
    from evoseed.bench.dpnv import POPULATION_SETTINGS, STRATEGIES

    assert set(STRATEGIES) == {"openai-es", "sss", "cmaes", "xnes", "snes"}
    for algo, settings in POPULATION_SETTINGS.items():
        result = run_once(algo, 1, 100)
        assert result.generations == 100 // settings["popsize"]
        assert result.evaluations == result.generations * settings["popsize"]


def test_bench_dpnv_json(capsys):
    assert main(["bench", "dpnv", "--algo", "openai-es", "--runs", "2", "--budget", "60", "--seed", "3",
                 "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert (summary["runs"], summary["solved"], summary["budget"], summary["seeds"]) == (2, 0, 60, [3, 4])
    assert summary["success_rate"] == 0.0 and summary["mean_evaluations"] is None


@pytest.mark.parametrize("argv, expected", [
    (["--algo", "neat"], "--algo 'neat': unknown strategy (known: cmaes, openai-es, snes, sss, xnes)"),
])
def test_bad_algo_is_one_line_exit_2(capsys, argv, expected):
    assert main(["bench", "dpnv", *argv]) == 2
    err = capsys.readouterr().err
    assert err == f"evoseed: error: {expected}\n"


@pytest.mark.parametrize("argv", [["--runs", "0"], ["--runs", "x"], ["--budget", "0"], ["--budget", "-3"],
                                  ["--seed", "-1"], ["--budget", "1e5"]])
def test_bad_numbers_are_argparse_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "dpnv", *argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and argv[0] in err.splitlines()[-1]
