"""A generation's evaluations over the ranks: the episode plan, the schedule of chunks, the one message
a rank sends, the phase runner, and the evaluator the generation step calls."""

from evoseed.evaluation.evaluator import Evaluator, SampleResults, TestResults
from evoseed.evaluation.phase import PhaseTimes

__all__ = ["Evaluator", "PhaseTimes", "SampleResults", "TestResults"]
