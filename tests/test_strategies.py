"""SSS, CMA-ES, xNES and sNES: equal to their readable references, converging, on the shared seed
(bit-identical for any worker count, resumed exactly), and their config errors."""

import filecmp
import math

import numpy as np
import pytest

from evoseed.config import ConfigError, parse_config
from evoseed.errors import EvoseedError
from evoseed.es.cmaes import CMAES, CMAParameters
from evoseed.es.noise import perturbation
from evoseed.reference.population import reference_cmaes, reference_snes, reference_sss, reference_xnes
from evoseed.es.registry import POPULATION_STRATEGIES
from evoseed.es.snes import SNES
from evoseed.es.sss import SSS
from evoseed.es.xnes import XNES
from evoseed.io.checkpoint import load_checkpoint
from evoseed.io.files import load_stats
from evoseed.parallel import SerialCommunicator
from evoseed.train import train
from test_train import FILES, cli

ALGOS = ("SSS", "CMAES", "xNES", "sNES")


def sphere(x):
    return float(np.sum(np.asarray(x) ** 2))


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def noisy_fitness(x):
    """Maximised; a NaN for one region, to check that NaN ranks as the worst everywhere alike."""
    value = -rosenbrock(x)
    return math.nan if x[0] > 1.5 else value


def run_object(es, fitness_fn, generations):
    for _ in range(generations):
        X = es.ask()
        es.tell(np.array([fitness_fn(x) for x in X]))
    return es


# -- each object equal to its reference ---------------------------------------------------------


def test_sss_equals_reference():
    x0 = np.linspace(-1.0, 1.0, 7)
    es = SSS(x0, popsize=8, seed=4, noise_std=0.3)
    population = np.tile(x0, (8, 1))
    for g in range(1, 6):
        population, best = reference_sss(population, g, noisy_fitness, 0.3, seed=4)
    run_object(es, noisy_fitness, 5)
    np.testing.assert_array_equal(es.state.population, population)  # element-wise ops only: exact
    np.testing.assert_array_equal(es.state.centroid, best)


def test_snes_equals_reference():
    x0 = np.linspace(-1.0, 1.0, 7)
    es = SNES(x0, popsize=10, seed=5)
    mu, sigma = x0.copy(), np.ones(7)
    for g in range(1, 6):
        mu, sigma = reference_snes(mu, sigma, g, noisy_fitness, 10, seed=5)
    run_object(es, noisy_fitness, 5)
    np.testing.assert_array_equal(es.state.centroid, mu)  # element-wise ops in the same order: exact
    np.testing.assert_array_equal(es.state.sigma, sigma)


def test_xnes_equals_reference():
    x0 = np.linspace(-1.0, 1.0, 7)
    es = XNES(x0, popsize=10, seed=6)
    mu, log_a = x0.copy(), np.zeros((7, 7))
    for g in range(1, 6):
        mu, log_a = reference_xnes(mu, log_a, g, noisy_fitness, 10, seed=6)
    run_object(es, noisy_fitness, 5)
    # matrix products grouped differently (BLAS): equal to rounding
    np.testing.assert_allclose(es.state.centroid, mu, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(es.state.log_a, log_a, rtol=1e-12, atol=1e-13)
    assert np.abs(log_a).max() > 1e-3  # the covariance did adapt


def test_xnes_initial_step_size():
    """sigma0 = 0.3: generation 1 samples x0 + 0.3 z_k (z_k the keyed normals, built here by the noise
    function alone), and the run equals the reference started from log A = ln(0.3) I."""
    x0 = np.linspace(-1.0, 1.0, 7)
    es = XNES(x0, popsize=10, seed=6, sigma0=0.3)
    expected = np.array([x0 + 0.3 * perturbation(6, 1, k, 7) for k in range(10)])
    np.testing.assert_allclose(es.ask(), expected, rtol=1e-15, atol=1e-15)
    mu, log_a = x0.copy(), math.log(0.3) * np.eye(7)
    for g in range(1, 6):
        mu, log_a = reference_xnes(mu, log_a, g, noisy_fitness, 10, seed=6)
    run_object(es, noisy_fitness, 5)
    np.testing.assert_allclose(es.state.centroid, mu, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(es.state.log_a, log_a, rtol=1e-12, atol=1e-13)
    with pytest.raises(ValueError, match="sigma0"):
        XNES(x0, popsize=10, sigma0=0.0)


def test_one_blas_thread_finds_the_thread_pools_once(monkeypatch):
    """threadpoolctl's ``threadpool_limits`` scans the loaded libraries at every call (about 1.4 ms);
    ask and tell limited BLAS three times a generation, more than the linear algebra of DPNV's
    52-parameter network costs. 20 generations of CMA-ES must scan at most once, and BLAS must still
    be on one thread inside and back to its count outside."""
    import threadpoolctl

    from evoseed.es import population

    monkeypatch.setattr(population, "_BLAS", None, raising=False)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        scans = []
        original = threadpoolctl.ThreadpoolController.__init__

        def counting(self, *args, **kwargs):
            scans.append(1)
            original(self, *args, **kwargs)

        monkeypatch.setattr(threadpoolctl.ThreadpoolController, "__init__", counting)
        run_object(CMAES(np.linspace(-1.0, 1.0, 52), popsize=16, seed=3), lambda x: -sphere(x), 20)
        assert len(scans) <= 1
        monkeypatch.undo()

        def blas_threads():
            return {i["filepath"]: i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"}

        before = blas_threads()
        with population.one_blas_thread():
            inside = blas_threads()
        after = blas_threads()
    assert 2 in before.values() and set(inside.values()) == {1} and after == before


def test_cmaes_equals_reference():
    """Generation by generation from the object's state: B is an eigenvector basis, whose signs a change
    in the last bit of C may flip (a different, equally valid sample), so the runs are compared step by step."""
    es = CMAES(np.linspace(-1.0, 1.0, 7), popsize=10, seed=7)
    for g in range(1, 9):
        s = es.state
        mean, sigma, C, p_c, p_s = reference_cmaes(s.centroid, s.sigma, s.cov, s.path_c, s.path_s, g, noisy_fitness,
                                                   10, seed=7)
        run_object(es, noisy_fitness, 1)
        s = es.state
        np.testing.assert_allclose(s.centroid, mean, rtol=1e-12, atol=1e-14)
        assert s.sigma == pytest.approx(sigma, rel=1e-12)
        np.testing.assert_allclose(s.cov, C, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s.path_c, p_c, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s.path_s, p_s, rtol=1e-12, atol=1e-14)
    assert es.state.sigma != 0.5 and np.abs(es.state.cov - np.eye(7)).max() > 1e-3  # sigma and C did adapt


def test_cmaes_parameters_for_n_10_lambda_10():
    """EfficacyModernES's formulas worked by hand for n = 10, lambda = 10: mu = 5,
    w_i = ln 6 - ln i = (1.791759, 1.098612, 0.693147, 0.405465, 0.182322), sum 4.171305,
    sum of squares 5.095447, mu_eff = 4.171305^2 / 5.095447 = 3.414772; c_s = (mu_eff + 2) / (n + mu_eff + 3),
    c_c = 4 / 14."""
    p = CMAParameters(nparams=10, popsize=10)
    assert p.weights[:5] == pytest.approx(np.array([1.791759, 1.098612, 0.693147, 0.405465, 0.182322]) / 4.171305,
                                          rel=1e-5)
    assert not p.weights[5:].any()
    assert p.mu_eff == pytest.approx(3.414772, rel=1e-6)
    assert p.c_s == pytest.approx(5.414772 / 16.414772, rel=1e-6)
    assert p.c_c == pytest.approx(4 / 14)
    assert p.chi_n == pytest.approx(math.sqrt(10) * (1 - 1 / 40 + 1 / 2100))


def test_candidates_are_keyed_and_shared_out_alike():
    """Candidate k of generation g: its own keyed normals; any share of pairs gives the rows of ask()."""
    for name, cls in POPULATION_STRATEGIES.items():
        es = cls(np.linspace(-1, 1, 9), popsize=8, seed=11)
        run_object(es, lambda x: -sphere(x), 2)
        X = es.ask()
        np.testing.assert_array_equal(es.candidates([3, 1]), X[[6, 7, 2, 3]], err_msg=name)
    es = SNES(np.zeros(9), popsize=8, seed=11)
    np.testing.assert_array_equal(es.ask()[5], perturbation(11, 1, 5, 9))  # mu = 0, sigma = 1


def test_generalisation_candidate_is_the_best_sample_or_the_centroid():
    for name, cls in POPULATION_STRATEGIES.items():
        es = cls(np.linspace(-1, 1, 9), popsize=8, seed=12)
        run_object(es, lambda x: -sphere(x), 2)
        X = es.ask()
        fitness = np.array([-sphere(x) for x in X])
        fitness[5] = fitness.max()  # a tie: the lower index is the best
        best = int(np.argmax(fitness))
        np.testing.assert_array_equal(es.generalisation_candidate(fitness, -np.inf), X[best], err_msg=name)
        np.testing.assert_array_equal(es.generalisation_candidate(fitness, fitness[best] + 1.0), es.state.centroid)
        np.testing.assert_array_equal(es.generalisation_candidate(fitness, fitness[best]), X[best])  # ties: sample


# -- behaviour: they optimise -------------------------------------------------------------------


@pytest.mark.parametrize("name", ALGOS)
def test_converges_on_the_sphere(name):
    kw = {"noise_std": 0.1} if name == "SSS" else {}
    x0 = np.full(10, 3.0)
    es = POPULATION_STRATEGIES[name](x0, popsize=12, seed=3, **kw)
    run_object(es, lambda x: -sphere(x), 300)
    assert sphere(es.state.centroid) < 1e-3 * sphere(x0)  # 90 -> below 0.09


#: f(centroid) after 300 generations of 12 on the 6-D Rosenbrock from 0 (f = 5): CMA-ES and xNES
#: follow the valley; the separable sNES and SSS's fixed mutation only make progress.
ROSENBROCK_BOUND = {"CMAES": 1e-8, "xNES": 1e-4, "sNES": 3.5, "SSS": 4.75}


@pytest.mark.parametrize("name", ALGOS)
def test_progress_on_rosenbrock(name):
    kw = {"noise_std": 0.1} if name == "SSS" else {}
    es = POPULATION_STRATEGIES[name](np.zeros(6), popsize=12, seed=3, **kw)
    run_object(es, lambda x: -rosenbrock(x), 300)
    assert rosenbrock(es.state.centroid) < ROSENBROCK_BOUND[name]


def test_state_round_trips_through_checkpoint_arrays():
    for name, cls in POPULATION_STRATEGIES.items():
        es = cls(np.linspace(-1, 1, 5), popsize=6, seed=2)
        run_object(es, lambda x: -sphere(x), 3)
        scalars, arrays = es.state.to_arrays()
        back = type(es.state).from_arrays(scalars, arrays)
        assert back.fingerprint() == es.state.fingerprint(), name
        again = cls(np.linspace(-1, 1, 5), popsize=6, seed=2)
        again.state = back
        np.testing.assert_array_equal(again.ask(), es.ask(), err_msg=name)


# -- training runs: ErDpole, bit-identical for any worker count, exact resume --------------------

SMALL = """[ADAPT]
environment = ErDpole
maxmsteps = {maxmsteps}
sampleSize = 8
sameenvcond = {same}
noiseStdDev = 0.02
algo = {algo}
checksumeach = 1
checkpointeach = 2
[POLICY]
ntrials = 2
nttrials = 5
maxsteps = 150
nhiddens = 10
bias = 1
out_type = 2
architecture = 3
afunction = 3
"""


def small_config(tmp_path, algo, maxmsteps=0.012, same=1):
    path = tmp_path / f"{algo}.ini"
    path.write_text(SMALL.format(algo=algo, maxmsteps=maxmsteps, same=same))
    return path


@pytest.mark.parametrize("algo,workers,same", [("SSS", (1, 2, 3), 1), ("CMAES", (1, 2, 3), 0), ("xNES", (1, 2), 1),
                                               ("sNES", (1, 2), 0)])
def test_training_files_identical_for_any_worker_count(tmp_path, algo, workers, same):
    config = small_config(tmp_path, algo, same=same)
    for w in workers:
        proc = cli("train", "-f", config, "-s", 3, "-d", tmp_path / f"w{w}", "-w", w, "-q")
        assert proc.returncode == 0, proc.stderr
    for name in FILES:
        f = name.format(s=3)
        for w in workers[1:]:
            assert filecmp.cmp(tmp_path / "w1" / f, tmp_path / f"w{w}" / f, shallow=False), (f, w)
    stats = load_stats(tmp_path / "w1" / "statS3.npy")
    assert len(stats) >= 5 and stats[-1, 0] >= 12_000
    meta, arrays = load_checkpoint(tmp_path / "w1" / "checkpointS3.npz")
    assert set(meta["checkpoint_arrays"]) <= set(arrays) and "m" not in arrays


@pytest.mark.parametrize("algo", ALGOS)
def test_resume_is_exact(tmp_path, algo):
    config = small_config(tmp_path, algo)
    comm = SerialCommunicator()
    train(str(config), seed=2, outdir=str(tmp_path / "full"), comm=comm, quiet=True)
    train(str(config), seed=2, outdir=str(tmp_path / "cut"), comm=comm, quiet=True, max_generations=3)
    assert load_checkpoint(tmp_path / "cut" / "checkpointS2.npz")[0]["generation"] == 3
    train(None, outdir=str(tmp_path / "cut"), comm=comm, quiet=True, resume=True, max_generations=10**6)
    for name in FILES:
        f = name.format(s=2)
        assert (tmp_path / "full" / f).read_bytes() == (tmp_path / "cut" / f).read_bytes(), f


def test_erdpole_training_improves(tmp_path):
    """A few generations of each strategy on ErDpole: the best fitness rises above the first generation's."""
    comm = SerialCommunicator()
    for algo in ALGOS:
        config = small_config(tmp_path, algo, maxmsteps=0.03)
        train(str(config), seed=1, outdir=str(tmp_path / algo), comm=comm, quiet=True)
        stats = load_stats(tmp_path / algo / "statS1.npy")
        first_best, last_best = stats[0, 1], stats[-1, 1]
        assert last_best > first_best, algo


# -- config ---------------------------------------------------------------------------------------


def config_text(algo, sample_size=8, extra=""):
    return f"[ADAPT]\nenvironment = ErDpole\nalgo = {algo}\nsampleSize = {sample_size}\n{extra}"


@pytest.mark.parametrize("algo", ALGOS)
def test_config_accepts_the_strategies(algo):
    assert parse_config(config_text(algo)).adapt.algo == algo


@pytest.mark.parametrize("algo", ALGOS)
def test_odd_population_is_refused_in_one_line(algo):
    with pytest.raises(ConfigError) as err:
        parse_config(config_text(algo, sample_size=7), source="x.ini")
    message = str(err.value)
    assert message.startswith(f"x.ini: [ADAPT] sampleSize = 7: not supported by evoseed with algo = {algo}")
    assert "\n" not in message


def test_reduce_noise_mode_is_openai_es_only():
    with pytest.raises(ConfigError, match=r"x.ini: \[ADAPT\] noise_mode = 'reduce': not supported by evoseed "
                                          r"with algo = CMAES"):
        parse_config(config_text("CMAES", extra="noise_mode = reduce\n"), source="x.ini")
    assert parse_config(config_text("Salimans", sample_size=7, extra="noise_mode = reduce\n")).adapt.sample_size == 7


@pytest.mark.parametrize("algo", ["pepg", "coevo2", "coevo2r"])
def test_other_evorobotpy_algorithms_still_refused(algo):
    with pytest.raises(ConfigError) as err:
        parse_config(config_text(algo), source="x.ini")
    assert str(err.value) == (f"x.ini: [ADAPT] algo = {algo!r}: not supported by evoseed "
                              f"(supported: Salimans (OpenAI-ES), SSS, CMAES, xNES, sNES)")
    assert isinstance(err.value, EvoseedError)
