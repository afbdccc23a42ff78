"""The ``evoseed`` command: argument parsing only; each subcommand calls one function elsewhere.

Errors the user can fix (:class:`evoseed.errors.EvoseedError`) print one line and exit with
status 2; they never show a traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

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

    train = commands.add_parser("train", help="run the evolution strategy (evorobotpy's es.py)")
    train.add_argument("-f", "--config", default=None, help="the .ini file (evorobotpy format)")
    train.add_argument("--resume", metavar="OUTDIR", default=None,
                       help="continue the run an earlier evoseed train wrote in OUTDIR (on as many workers "
                            "as before, or -w N)")
    train.add_argument("-s", "--seed", type=_nonnegative_int, default=1, help="run seed (default 1)")
    train.add_argument("-n", "--replications", type=_positive_int, default=1,
                       help="number of seeds to run one after the other: seed, seed+1, ... (default 1)")
    train.add_argument("-w", "--workers", type=_positive_int, default=None,
                       help="start this many MPI processes with the installed mpiexec "
                            "(or launch evoseed itself with mpiexec -n N / srun)")
    train.add_argument("-d", "--outdir", default=".", help="output folder (default: the current folder)")
    train.add_argument("--maxmsteps", type=float, default=None,
                       help="override the config's [ADAPT] maxmsteps (millions of steps)")
    train.add_argument("--max-generations", type=_positive_int, default=None,
                       help="also stop after this many generations (benchmarks, smoke tests)")
    train.add_argument("-q", "--quiet", action="store_true",
                       help="no per-generation lines (the header and the summary stay)")
    train.add_argument("--overwrite", action="store_true",
                       help="replace the files of an earlier run of the same seed in the output folder")

    plot = commands.add_parser("plot", help="learning curves and a summary table from statS*.npy files")
    plot.add_argument("-d", "--outdir", required=True, nargs="+",
                      help="folder with statS<seed>.npy files; more folders of the same task are drawn beside it")
    plot.add_argument("--out", default=None, help="image file (default OUTDIR/curves.png; .png, .pdf, .svg)")
    plot.add_argument("--reference", nargs="?", const="evorobotpy", default=None,
                      help="overlay another folder of stat files; alone: evorobotpy's bundled results")
    scale = plot.add_mutually_exclusive_group()
    scale.add_argument("--log-x", dest="log_x", action="store_true", default=None, help="logarithmic steps axis")
    scale.add_argument("--linear-x", dest="log_x", action="store_false", help="linear steps axis")
    plot.add_argument("--json", action="store_true", help="end with one JSON line of the summary")

    render = commands.add_parser("render", help="animate the double pole under a saved genotype")
    render.add_argument("-f", "--config", required=True, help="the .ini file (evorobotpy format)")
    render.add_argument("-t", "--genotype", required=True, help="a .npy genotype, e.g. bestgS1.npy")
    render.add_argument("--episodes", type=_positive_int, default=1, help="episodes to show (default 1)")
    render.add_argument("--out", default=None, help="FILE.gif or FILE.mp4 (default: a live window if a display exists)")
    render.add_argument("--seed", type=_nonnegative_int, default=1, help="seed of the episodes (as evoseed test)")
    render.add_argument("--fps", type=_positive_int, default=25, help="frames per second (default 25)")
    render.add_argument("--every", type=_positive_int, default=None, help="draw every k-th step")
    render.add_argument("--max-frames", type=_positive_int, default=None, help="cap on the frames drawn")

    bench = commands.add_parser("bench", help="measure speed (figures quoted in README.md)")
    bench.add_argument("what", choices=["rollout", "train", "large", "env", "dpnv", "scale"],
                       help="rollout: kernel steps/s on one core; train: whole runs at several rank counts; "
                            "large: noise modes for 541..10^6-parameter networks; env: where an episode's time "
                            "goes in a Gymnasium or PyBullet environment; dpnv: a strategy on the classic double "
                            "pole without velocities, evaluations to solve (docs/dpnv.md); scale: predicted time a "
                            "generation and efficiency on 1..1024 ranks from measured costs (docs/scaling.md)")
    bench.add_argument("-f", "--config", default=None,
                       help="train: the config (default configs/ErDpole.ini); env: (default configs/Hopper-v5.ini)")
    bench.add_argument("--ranks", default="1,2,4,8", help="train: rank counts, comma-separated (default 1,2,4,8)")
    bench.add_argument("--maxmsteps", type=float, default=20.0, help="train: budget of each run (default 20)")
    bench.add_argument("--repeat", type=_positive_int, default=1,
                       help="train: run each rank count this many times, interleaved; report the median")
    bench.add_argument("--kernel", default="scalar,lanes",
                       help="rollout: the double-pole kernels to time, comma-separated (default scalar,lanes)")
    bench.add_argument("--algo", default="openai-es", help="dpnv: the strategy (default openai-es)")
    bench.add_argument("--runs", type=_positive_int, default=50, help="dpnv: independent runs (default 50)")
    bench.add_argument("--budget", type=_positive_int, default=None,
                       help="dpnv: evaluations allowed per run (default 100000)")
    bench.add_argument("--seed", type=_nonnegative_int, default=1,
                       help="dpnv: seed of the first run; run k has seed + k (default 1)")
    bench.add_argument("--costs", default=None, metavar="FILE.npz",
                       help="scale: the measured costs (default benchmarks/scale_ErDpole.npz); with --measure, "
                            "where to write them")
    bench.add_argument("--measure", default=None, metavar="RUN_DIR",
                       help="scale: measure the generations after the checkpoint of the run in RUN_DIR first")
    bench.add_argument("--json", action="store_true", help="end with one JSON line of the results")
    return parser


def run() -> None:
    """The console script (and ``python -m evoseed``): :func:`main` with the process's signals set up.

    ``train`` records stop signals from its first moment (before numba and MPI load), and ignores
    them once it is over: Python's exit puts default handlers back, and a late stop signal (a third
    Ctrl-C, a forwarded SIGUSR1) must not kill a process that has already written everything.
    A rank started by ``-w`` first says who it is (:func:`evoseed.job_report.register_rank`), so that
    the launcher can name it should it die.
    """
    argv = sys.argv[1:]
    training = argv[:1] == ["train"]
    if training:
        from evoseed.job_report import register_rank
        from evoseed.signals import catch_early

        catch_early()
        register_rank()
    code = main(argv)
    if training:
        from evoseed.launch import EXIT_FILE_VARIABLE
        from evoseed.signals import ignore_stops

        ignore_stops()
        exit_file = os.environ.get(EXIT_FILE_VARIABLE)  # a rank of -w under Open MPI (evoseed.launch)
        if exit_file and code:
            with open(exit_file, "a") as f:
                f.write(f"{code}\n")
    sys.exit(code)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    if not argv:  # the commands, not just the usage line
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        if args.command == "test":
            from evoseed.postevaluate import test_genotype

            test_genotype(args.config, args.genotype, episodes=args.episodes, seed=args.seed,
                          as_json=args.json)
        elif args.command == "train":
            return _train(args, argv)
        elif args.command == "plot":
            import json

            from evoseed.published import published_dir
            from evoseed.plot import plot_runs

            from evoseed.plot import run_environment

            reference = args.reference
            if reference == "evorobotpy":  # the bundled runs of the task at hand
                reference = str(published_dir(run_environment(Path(args.outdir[0]))))
            result = plot_runs(args.outdir[0], out_file=args.out, reference_dir=reference, log_x=args.log_x,
                               other_dirs=args.outdir[1:])
            if args.json:
                print(json.dumps(result, default=str))
        elif args.command == "render":
            from evoseed.render import render_episodes

            render_episodes(args.config, args.genotype, episodes=args.episodes, out_file=args.out, seed=args.seed,
                            fps=args.fps, max_frames=args.max_frames, every=args.every)
        elif args.command == "bench" and args.what == "dpnv":
            from evoseed.bench_dpnv import DEFAULT_BUDGET, bench_dpnv

            bench_dpnv(args.algo, args.runs, budget=DEFAULT_BUDGET if args.budget is None else args.budget,
                       seed=args.seed, as_json=args.json)
        elif args.command == "bench" and args.what == "scale":
            from evoseed.scale.model import run_scale

            run_scale(args.config, costs_path=args.costs, as_json=args.json, measure_dir=args.measure)
        elif args.command == "bench":
            from evoseed.bench import run_bench

            try:  # ASCII digits only: int() would also take "1_0", " 2" and other scripts' digits
                if not all(r.isascii() and r.isdigit() for r in args.ranks.split(",")):
                    raise ValueError(args.ranks)
                ranks = tuple(int(r) for r in args.ranks.split(","))
            except ValueError:
                raise EvoseedError(f"--ranks {args.ranks!r}: expected comma-separated integers, e.g. 1,2,4") from None
            _check_bench_arguments(args, ranks)  # before any benchmark starts, not in its 10th run
            kernels = tuple(args.kernel.split(","))
            if not kernels or any(k not in ("scalar", "lanes") for k in kernels) or len(set(kernels)) < len(kernels):
                raise EvoseedError(f"--kernel {args.kernel!r}: expected scalar, lanes or scalar,lanes")
            run_bench(args.what, as_json=args.json, config=args.config, ranks=ranks, maxmsteps=args.maxmsteps,
                      repeat=args.repeat, kernels=kernels)
    except EvoseedError as err:
        if not err.quiet:  # a copy of an error every MPI rank raised: rank 0 speaks for all
            label = "error: " if err.is_error else ""
            print(f"evoseed: {label}{_one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("evoseed: interrupted", file=sys.stderr)
        return 130
    return 0


def _one_line(message: str) -> str:
    """``message`` with its line breaks escaped: a file name may hold one, and an error is one line."""
    return "".join(c.encode("unicode_escape").decode("ascii") if c in _LINE_BREAKS else c for c in message)


_LINE_BREAKS = frozenset("\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029")  # what str.splitlines() breaks on


def _check_bench_arguments(args, ranks: tuple[int, ...]) -> None:
    """``bench``'s numbers, checked up front (a bad one would otherwise fail inside a benchmark run)."""
    import math

    from evoseed.launch import check_worker_count

    if not ranks or min(ranks) < 1:
        raise EvoseedError(f"--ranks {args.ranks!r}: rank counts must be positive integers, e.g. 1,2,4")
    try:
        check_worker_count(max(ranks))  # each benchmark run is an evoseed train -w RANKS
    except EvoseedError as err:
        raise EvoseedError(f"--ranks {args.ranks!r}: {err}") from None
    m = args.maxmsteps
    if not (math.isfinite(m) and math.isfinite(m * 1e6) and round(m * 1e6) >= 1):
        raise EvoseedError(f"--maxmsteps {m}: expected a number > 0 (millions of steps, at least 1e-06)")


def _train(args, argv: list[str]) -> int:
    from evoseed.launch import launch_workers, resume_workers
    from evoseed.parallel import launched_by_mpi

    if args.resume is not None and args.workers is None and not launched_by_mpi():
        args.workers = resume_workers(args.resume)
    if args.workers is not None and args.workers > 1:
        if launched_by_mpi():
            raise EvoseedError("-w: evoseed is already running under an MPI launcher; use either -w N or mpiexec -n N")
        return launch_workers(args, argv)
    if args.resume is None and args.config is None:
        raise EvoseedError("train: give a config with -f CONFIG (or --resume OUTDIR)")
    from evoseed.train import train

    train(args.config, seed=args.seed, replications=args.replications,
          outdir=args.resume if args.resume is not None else args.outdir, quiet=args.quiet,
          maxmsteps=args.maxmsteps, max_generations=args.max_generations, resume=args.resume is not None,
          overwrite=args.overwrite)
    return 0


if __name__ == "__main__":
    sys.exit(main())
