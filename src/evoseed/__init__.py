"""evoseed: the OpenAI evolution strategy (Salimans et al. 2017) run in parallel over MPI with
shared random seeds, compatible with evorobotpy's configs and files."""

__version__ = "0.1.0"
