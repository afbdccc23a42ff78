"""``evoseed bench dpnv``: a strategy on the classic double pole without velocities, as the literature counts.

Each generation the strategy asks for its candidates; each is evaluated once with Gruau's fitness from the
start state (:class:`evoseed.rollouts.dpnv.DPNV`; one network evaluated once = one *evaluation*, as Stanley and
Miikkulainen 2002 count them); the generation's best candidate (the first of the highest fitness, NEAT's
"champion") then takes the literature's success test, the 100,000-step test and the 625-start
generalisation test, which no paper counts as evaluations. The candidate is tested only if it balanced all
1,000 steps of its trial: the long test starts from the same state, so any other fails it for certain,
at the step where the trial failed. The tests are deterministic, so a champion met again bit for bit (SSS
re-evaluates its surviving parents every generation) reuses its outcome: the long test and the
generalisation test cost up to 0.11 s and 0.34 s, up to 20 generations of fitness trials, so :class:`SuccessTest`
decides each champion's outcome (the same as :meth:`DPNV.check_solution`'s) by the cheapest way to find it
false. A run ends when that champion is a solution, or before the generation that would take it beyond the
evaluation budget.

Strategies come by name from :data:`STRATEGIES`: anything with ``ask() -> (popsize, n)`` and
``tell(fitness)`` (fitness maximised) fits, built from (x0, seed) by its factory. Settings: docs/dpnv.md.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from evoseed.envs import physics
from evoseed.envs.dpnv import GENERALISATION_FRACTIONS, GENERALISATION_PASS, LONG_TEST_STEPS, TRIAL_STEPS
from evoseed.envs.physics import PoleConstants
from evoseed.errors import EvoseedError
from evoseed.policies.codes import ARCH_RECURRENT, LOGISTIC, TANH
from evoseed.rollouts.dpnv import DPNV


class AskTellStrategy(Protocol):
    """What the driver needs of a strategy (:class:`evoseed.es.openai_es.OpenAIES` is one)."""

    def ask(self) -> np.ndarray: ...

    def tell(self, fitness: np.ndarray): ...


@dataclass(frozen=True)
class StrategyEntry:
    """A strategy of the registry: its factory (x0, seed) -> strategy, and its settings, for the report."""

    make: Callable[[np.ndarray, int], AskTellStrategy]
    settings: dict


#: OpenAI-ES settings for DPNV (chosen by a short sweep, docs/dpnv.md section 4).
OPENAI_ES_SETTINGS = {"pairs": 10, "noise_std": 0.1, "stepsize": 0.05, "wdecay": False}


def _openai_es(x0: np.ndarray, seed: int) -> AskTellStrategy:
    from evoseed.es.openai_es import OpenAIES

    return OpenAIES(x0, seed=seed, **OPENAI_ES_SETTINGS)


#: The population strategies' settings for DPNV (docs/dpnv.md section 4): lambda = 16 (CMA-ES's default
#: 4 + floor(3 ln 52) = 15, made even for the evaluator's pairs) and an initial step size of 0.1, OpenAI-ES's
#: noise here, chosen by a 3-seed sweep: the ErDpole step sizes 0.5 (CMA-ES) and 1 (xNES, sNES) drive the
#: 52 weights into saturation and the runs settle on networks that fail the long test. SSS: OpenAI-ES's
#: noise and pairs (not tuned: 0 of 3 in the sweep).
POPULATION_SETTINGS = {"sss": {"popsize": 20, "noise_std": 0.1}, "cmaes": {"popsize": 16, "sigma0": 0.1},
                       "xnes": {"popsize": 16, "sigma0": 0.1}, "snes": {"popsize": 16, "sigma0": 0.1}}


def _population(name: str) -> Callable[[np.ndarray, int], AskTellStrategy]:
    def make(x0: np.ndarray, seed: int) -> AskTellStrategy:
        from evoseed.es.registry import POPULATION_STRATEGIES

        cls = {"sss": "SSS", "cmaes": "CMAES", "xnes": "xNES", "snes": "sNES"}[name]
        return POPULATION_STRATEGIES[cls](x0, seed=seed, **POPULATION_SETTINGS[name])

    return make


#: Strategies by the name ``--algo`` takes.
STRATEGIES: dict[str, StrategyEntry] = {
    "openai-es": StrategyEntry(_openai_es, OPENAI_ES_SETTINGS),
    **{name: StrategyEntry(_population(name), settings) for name, settings in POPULATION_SETTINGS.items()},
}

#: The network: evorobotpy's Elman net (architecture 1), 3 inputs, this many tanh hidden units, 1 logistic output.
HIDDEN_UNITS = 5
#: Default evaluation budget of a run.
DEFAULT_BUDGET = 100_000


def make_network():
    """The DPNV network (see :data:`HIDDEN_UNITS`); 52 parameters."""
    from evoseed.policies import make_network as make

    return make(ARCH_RECURRENT, 3, HIDDEN_UNITS, 1, bias=True, afunction=TANH, out_type=LOGISTIC)


#: The success test's first look: a champion that falls within the long test's first this many steps fails it.
LONG_TEST_PREFIX = 10_000
#: The generalisation starts (625).
_STARTS = len(GENERALISATION_FRACTIONS) ** 4
#: Generalisation trials that may fail before a network can no longer reach GENERALISATION_PASS of 625.
_GENERALISATION_FAILURES_ALLOWED = _STARTS - GENERALISATION_PASS


class SuccessTest:
    """The literature's success test (:meth:`DPNV.check_solution`: the 100,000-step test, then at least 200
    of the 625 generalisation starts) of a run's champions, giving the same verdict and, for a solution, the
    same generalisation count, at less cost. Calling it on a genotype returns (solved, generalisation of the
    solution or -1). The checks, in order, each stopping the test as soon as the network fails:

    1. the long test's first ``prefix`` steps (default :data:`LONG_TEST_PREFIX`; the start and the network
       are the long test's, so a network that falls there falls at the same step in the long test);
    2. the generalisation starts, taken in ascending order of the steps the run's last champion to run them
       balanced from them (the trials are independent, each from a reset network, so the order changes no
       count), stopped at the 426th failure: at most 199 of 625 can then pass;
    3. the whole long test, from the start (the prefix is run again).

    A network that passes 2 has run all 625 starts, so a solution's generalisation is the full count. A
    converged run that keeps finding networks which pass the long test but generalise to a few dozen starts
    pays step 1 and the short failing trials of step 2, not 0.45 s a generation. A genotype met again
    (SSS's surviving parent) keeps its outcome.
    """

    def __init__(self, task: DPNV, prefix: int = LONG_TEST_PREFIX):
        self.task, self.prefix = task, prefix
        self.outcomes: dict[bytes, tuple[bool, int]] = {}
        self.steps_seen = np.zeros(_STARTS, dtype=np.int64)  # each start's steps, from the last champion that ran it

    def __call__(self, params_n: np.ndarray) -> tuple[bool, int]:
        key = np.ascontiguousarray(params_n, dtype=np.float64).tobytes()
        outcome = self.outcomes.get(key)
        if outcome is None:
            outcome = self.outcomes[key] = self.decide(params_n)
        return outcome

    def decide(self, params_n: np.ndarray) -> tuple[bool, int]:
        """The test itself, without the memory of outcomes."""
        if self.task.balances(params_n, self.prefix) < self.prefix:
            return False, -1
        order = np.argsort(self.steps_seen, kind="stable")
        balanced = self.task.generalisation_until(params_n, order, _GENERALISATION_FAILURES_ALLOWED + 1)
        ran = balanced >= 0
        self.steps_seen[ran] = balanced[ran]
        generalisation = int(np.sum(balanced == TRIAL_STEPS))
        if not ran.all() or generalisation < GENERALISATION_PASS:
            return False, -1
        if self.task.long_test(params_n) < LONG_TEST_STEPS:
            return False, -1
        return True, generalisation


@dataclass
class RunResult:
    """One run: solved within the budget or not, evaluations used, the solution's test results."""

    seed: int
    solved: bool
    evaluations: int
    generations: int
    generalisation: int  # of 625, of the solution (-1: no solution)
    seconds: float
    solution: list | None = None  # the solving genotype


def run_once(algo: str, seed: int, budget: int, network=None, constants: PoleConstants = physics.DPNV) -> RunResult:
    """One run of ``algo`` on DPNV with the run seed ``seed`` (it draws x0, Xavier-initialised, and keys
    the strategy's noise); ``constants``: the physics (e.g. NEAT's frictionless cart, docs/dpnv.md)."""
    entry = STRATEGIES[algo]
    network = make_network() if network is None else network
    task = DPNV(network, constants)
    x0 = network.xavier_init(np.random.default_rng(seed))
    strategy = entry.make(x0, seed)
    evaluations = generations = 0
    success_test = SuccessTest(task)
    start = time.perf_counter()
    while True:
        candidates = strategy.ask()
        if evaluations + len(candidates) > budget:
            break
        balanced, fitness = task.fitness(candidates)
        evaluations += len(candidates)
        generations += 1
        champion = int(np.argmax(fitness))
        if balanced[champion] == TRIAL_STEPS:
            solved, generalisation = success_test(candidates[champion])
            if solved:
                return RunResult(seed, True, evaluations, generations, generalisation,
                                 time.perf_counter() - start, candidates[champion].tolist())
        strategy.tell(fitness)
    return RunResult(seed, False, evaluations, generations, -1, time.perf_counter() - start)


def summarise(algo: str, budget: int, results: list[RunResult]) -> dict:
    """Success rate, mean and median evaluations of the solved runs, mean generalisation of their solutions."""
    solved = [r for r in results if r.solved]
    evaluations = [r.evaluations for r in solved]
    return {
        "benchmark": "dpnv",
        "algo": algo,
        "settings": STRATEGIES[algo].settings,
        "network": f"Elman (evorobotpy architecture 1), 3-{HIDDEN_UNITS}-1, tanh hidden, logistic output, "
                   f"{make_network().nparams} parameters",
        "runs": len(results),
        "budget": budget,
        "solved": len(solved),
        "success_rate": len(solved) / len(results),
        "mean_evaluations": float(np.mean(evaluations)) if solved else None,
        "median_evaluations": float(np.median(evaluations)) if solved else None,
        "mean_generalisation": float(np.mean([r.generalisation for r in solved])) if solved else None,
        "seeds": [r.seed for r in results],
        "evaluations": [r.evaluations if r.solved else None for r in results],
        "generalisation": [r.generalisation if r.solved else None for r in results],
        "seconds": round(sum(r.seconds for r in results), 1),
    }


def check_arguments(algo: str, runs: int, budget: int, seed: int) -> None:
    """Every argument, before the first run starts."""
    if algo not in STRATEGIES:
        raise EvoseedError(f"--algo {algo!r}: unknown strategy (known: {', '.join(sorted(STRATEGIES))})")
    for name, value, low in (("--runs", runs, 1), ("--budget", budget, 1), ("--seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise EvoseedError(f"{name} {value!r}: expected an integer >= {low}")


def bench_dpnv(algo: str, runs: int, budget: int = DEFAULT_BUDGET, seed: int = 1, as_json: bool = False,
               out=None) -> dict:
    """Run ``runs`` independent runs (seeds seed, seed+1, ...), print one line each and a summary; with
    ``as_json`` end with one JSON line of :func:`summarise`. Returns the summary."""
    import sys

    out = sys.stdout if out is None else out
    check_arguments(algo, runs, budget, seed)
    results = []
    for k in range(runs):
        result = run_once(algo, seed + k, budget)
        results.append(result)
        outcome = (f"solved after {result.evaluations} evaluations, generalisation {result.generalisation}/625"
                   if result.solved else f"not solved in {result.evaluations} evaluations")
        print(f"dpnv {algo} seed {result.seed}: {outcome} ({result.generations} generations, {result.seconds:.1f} s)",
              file=out, flush=True)
    summary = summarise(algo, budget, results)
    mean = summary["mean_evaluations"]
    print(f"dpnv {algo}: {summary['solved']}/{runs} solved within {budget} evaluations"
          + (f"; evaluations mean {mean:.0f}, median {summary['median_evaluations']:.0f}; "
             f"generalisation mean {summary['mean_generalisation']:.1f}/625" if mean is not None else ""),
          file=out, flush=True)
    if as_json:
        print(json.dumps(summary), file=out, flush=True)
    return summary


__all__ = ["STRATEGIES", "StrategyEntry", "SuccessTest", "RunResult", "run_once", "summarise", "bench_dpnv", "make_network"]
