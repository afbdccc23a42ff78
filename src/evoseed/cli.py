"""The ``evoseed`` command: argument parsing only; each subcommand calls one function elsewhere.

Errors the user can fix (:class:`evoseed.errors.EvoseedError`) print one line and exit with
status 2; they never show a traceback.
"""

from __future__ import annotations

import argparse
import sys

from evoseed.errors import EvoseedError


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = _nonnegative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="evoseed", description=(
        "Parallel OpenAI-ES (Salimans et al. 2017) with shared random seeds, evorobotpy-compatible."))
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    test = commands.add_parser("test", help="post-evaluate a saved genotype (evorobotpy's -t)")
    test.add_argument("-f", "--config", required=True, help="the .ini file (evorobotpy format)")
    test.add_argument("-t", "--genotype", required=True, help="a .npy genotype, e.g. bestgS1.npy")
    test.add_argument("--episodes", type=_positive_int, default=None,
                      help="number of episodes (default: the config's nttrials)")
    test.add_argument("--seed", type=_nonnegative_int, default=1, help="seed of the test episodes (default 1)")
    test.add_argument("--json", action="store_true", help="end with one JSON line of the results")

    bench = commands.add_parser("bench", help="measure speed (figures quoted in README.md)")
    bench.add_argument("what", choices=["rollout"], help="rollout: kernel steps/s on one core")
    bench.add_argument("--json", action="store_true", help="end with one JSON line of the results")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "test":
            from evoseed.postevaluate import test_genotype

            test_genotype(args.config, args.genotype, episodes=args.episodes, seed=args.seed,
                          as_json=args.json)
        elif args.command == "bench":
            from evoseed.bench import run_bench

            run_bench(args.what, as_json=args.json)
    except EvoseedError as err:
        print(f"evoseed: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("evoseed: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
