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
    # None: not given (a --resume refuses -s, -n and -d); _train applies TRAIN_DEFAULTS after its checks
    train.add_argument("-s", "--seed", type=_nonnegative_int, default=None, help="run seed (default 1)")
    train.add_argument("-n", "--replications", type=_positive_int, default=None,
                       help="number of seeds to run one after the other: seed, seed+1, ... (default 1)")
    train.add_argument("-w", "--workers", type=_positive_int, default=None,
                       help="start this many MPI processes with the installed mpiexec "
                            "(or launch evoseed itself with mpiexec -n N / srun)")
    train.add_argument("-d", "--outdir", default=None, help="output folder (default: the current folder)")
    train.add_argument("--maxmsteps", type=float, default=None,
                       help="override the config's [ADAPT] maxmsteps (millions of steps)")
    train.add_argument("--max-generations", type=_positive_int, default=None,
                       help="also stop after this many generations (benchmarks, smoke tests)")
    train.add_argument("-q", "--quiet", action="store_true",
                       help="no per-generation lines (the header and the summary stay)")
    train.add_argument("--overwrite", action="store_true",
                       help="replace the files of an earlier run of the same seed in the output folder")

    _add_es_parser(commands)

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

    _add_bench_parsers(commands)
    return parser


def _add_es_parser(commands) -> None:
    """``evoseed es``: evorobotpy2's ``bin/es.py`` command line, its flags with their meanings (docs/evorobotpy2.md),
    and a few of ``train``'s own options."""
    es = commands.add_parser("es", help="evorobotpy2's es.py: evolve, or post-evaluate with -p -g, in the experiment "
                                        "folder", description="evorobotpy2's bin/es.py command line: replace "
                                        "'python ../bin/es.py' by 'evoseed es'.")
    es.add_argument("-f", "--fileini", default="", help="the .ini file (either dialect)")
    es.add_argument("-s", "--seed", type=_nonnegative_int, default=1, help="the seed (default 1; 0 evolves nothing)")
    es.add_argument("-n", "--nreplications", type=_positive_int, default=1,
                    help="replications, one after the other: seed, seed+1, ... (default 1)")
    es.add_argument("-w", "--workers", type=_positive_int, default=1, help="MPI processes (default 1)")
    es.add_argument("-p", "--postevaluate", action="store_true", help="post-evaluate the agent of -g")
    es.add_argument("-g", "--genofile", default=None, help="the genotype file, in the -o folder (e.g. bestgS1.npy)")
    es.add_argument("-d", "--displayneurons", action="store_true",
                    help="evorobotpy2 shows the neurons' activations during -p: evoseed has no such display")
    es.add_argument("-o", "--folder", default=".", help="the folder of the output files (default: the current one)")
    es.add_argument("--maxmsteps", type=float, default=None, help="evoseed's: override the config's maxmsteps")
    es.add_argument("--max-generations", type=_positive_int, default=None,
                    help="evoseed's: also stop after this many generations")
    es.add_argument("-q", "--quiet", action="store_true", help="evoseed's: no per-generation lines")
    es.add_argument("--overwrite", action="store_true",
                    help="evoseed's: replace the files of an earlier run of the same seed in the folder")


#: ``evoseed bench WHAT``: what each benchmark measures
BENCH_HELP = {
    "rollout": "kernel steps/s on one core",
    "train": "whole runs at several rank counts",
    "large": "noise modes for 541..10^6-parameter networks",
    "env": "where an episode's time goes in a Gymnasium or PyBullet environment",
    "dpnv": "a strategy on the classic double pole without velocities, evaluations to solve (docs/dpnv.md)",
    "scale": "predicted time a generation and efficiency on 1..1024 ranks from measured costs (docs/scaling.md)",
}


class _OwnOptionsParser(argparse.ArgumentParser):
    """A benchmark's parser: an option it does not take is its own usage error, not another benchmark's option."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)} (not options of {self.prog})")
        return namespace, extras


def _add_bench_parsers(commands) -> None:
    """``evoseed bench WHAT``: one sub-parser a benchmark, holding only the options it takes."""
    bench = commands.add_parser("bench", help="measure speed (figures quoted in docs/results.md)")
    whats = bench.add_subparsers(dest="what", required=True, metavar="what", parser_class=_OwnOptionsParser,
                                 help="the benchmark (evoseed bench WHAT -h: its options)")
    p = {name: whats.add_parser(name, help=text, description=text) for name, text in BENCH_HELP.items()}
    p["rollout"].add_argument("--kernel", default="scalar,lanes",
                              help="the double-pole kernels to time, comma-separated (default scalar,lanes)")
    p["train"].add_argument("-f", "--config", default=None, help="the config (default: the bundled ErDpole.ini)")
    p["train"].add_argument("--ranks", default="1,2,4,8", help="rank counts, comma-separated (default 1,2,4,8)")
    p["train"].add_argument("--maxmsteps", type=float, default=20.0, help="budget of each run (default 20)")
    p["train"].add_argument("--repeat", type=_positive_int, default=1,
                            help="run each rank count this many times, interleaved; report the median")
    p["large"].add_argument("--ranks", default=None, help="run on the largest of these rank counts (default 2)")
    p["env"].add_argument("-f", "--config", default=None,
                          help="a Gymnasium, PyBullet or MuJoCo config (default: the bundled Hopper-v5.ini)")
    p["dpnv"].add_argument("--algo", default="openai-es", help="the strategy (default openai-es)")
    p["dpnv"].add_argument("--runs", type=_positive_int, default=50, help="independent runs (default 50)")
    p["dpnv"].add_argument("--budget", type=_positive_int, default=None,
                           help="evaluations allowed per run (default 100000)")
    p["dpnv"].add_argument("--seed", type=_nonnegative_int, default=1,
                           help="seed of the first run; run k has seed + k (default 1)")
    p["scale"].add_argument("-f", "--config", default=None,
                            help="the config the costs are of (checked against the costs file; with --measure, "
                                 "the run's config)")
    p["scale"].add_argument("--costs", default=None, metavar="FILE.npz",
                            help="the measured costs (default: the bundled scale_ErDpole.npz); with --measure, "
                                 "where to write them")
    p["scale"].add_argument("--measure", default=None, metavar="RUN_DIR",
                            help="measure the generations after the checkpoint of the run in RUN_DIR first")
    for parser in p.values():
        parser.add_argument("--json", action="store_true", help="end with one JSON line of the results")


def run() -> None:
    """The console script (and ``python -m evoseed``): :func:`main` with the process's signals set up.

    ``train`` records stop signals from its first moment (before numba and MPI load), and ignores
    them once it is over: Python's exit puts default handlers back, and a late stop signal (a third
    Ctrl-C, a forwarded SIGUSR1) must not kill a process that has already written everything.
    A rank started by ``-w`` first says who it is (:func:`evoseed.launch.job_report.register_rank`), so that
    the launcher can name it should it die.
    """
    argv = sys.argv[1:]
    training = argv[:1] in (["train"], ["es"])
    if training:
        from evoseed.launch.job_report import register_rank
        from evoseed.signals import catch_early

        catch_early()
        register_rank()
    code = main(argv)
    if training:
        from evoseed.launch.workers import EXIT_FILE_VARIABLE
        from evoseed.signals import ignore_stops

        ignore_stops()
        exit_file = os.environ.get(EXIT_FILE_VARIABLE)  # a rank of -w under Open MPI (evoseed.launch.workers)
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
        elif args.command == "es":
            return _es(args, argv)
        elif args.command == "plot":
            import json

            from evoseed.plot import plot_runs
            from evoseed.published import published_dir, run_environment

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
        elif args.command == "bench":
            _bench(args)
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


def _bench(args) -> None:
    """``evoseed bench WHAT``, its options checked before any benchmark starts (not in its 10th run)."""
    if args.what == "dpnv":
        from evoseed.bench.dpnv import DEFAULT_BUDGET, bench_dpnv

        bench_dpnv(args.algo, args.runs, budget=DEFAULT_BUDGET if args.budget is None else args.budget,
                   seed=args.seed, as_json=args.json)
        return
    if args.what == "scale":
        from evoseed.bench.scale.model import run_scale

        run_scale(args.config, costs_path=args.costs, as_json=args.json, measure_dir=args.measure)
        return
    from evoseed.bench import run_bench

    options = {}
    if getattr(args, "ranks", None) is not None:
        options["ranks"] = _bench_ranks(args.ranks)
    if args.what == "train":
        _check_budget(args.maxmsteps)
        options.update(maxmsteps=args.maxmsteps, repeat=args.repeat)
    if args.what in ("train", "env"):
        options["config"] = args.config
    if args.what == "rollout":
        options["kernels"] = _bench_kernels(args.kernel)
    run_bench(args.what, as_json=args.json, **options)


def _bench_ranks(text: str) -> tuple[int, ...]:
    """``--ranks``: comma-separated positive counts that ``train -w`` takes here."""
    from evoseed.launch.workers import check_worker_count

    # ASCII digits only: int() would also take "1_0", " 2" and other scripts' digits
    if not all(r.isascii() and r.isdigit() for r in text.split(",")):
        raise EvoseedError(f"--ranks {text!r}: expected comma-separated integers, e.g. 1,2,4")
    ranks = tuple(int(r) for r in text.split(","))
    if min(ranks) < 1:
        raise EvoseedError(f"--ranks {text!r}: rank counts must be positive integers, e.g. 1,2,4")
    try:
        check_worker_count(max(ranks))  # each benchmark run is an evoseed train -w RANKS
    except EvoseedError as err:
        raise EvoseedError(f"--ranks {text!r}: {err}") from None
    return ranks


def _check_budget(m: float) -> None:
    import math

    if not (math.isfinite(m) and math.isfinite(m * 1e6) and round(m * 1e6) >= 1):
        raise EvoseedError(f"--maxmsteps {m}: expected a number > 0 (millions of steps, at least 1e-06)")


def _bench_kernels(text: str) -> tuple[str, ...]:
    kernels = tuple(text.split(","))
    if not kernels or any(k not in ("scalar", "lanes") for k in kernels) or len(set(kernels)) < len(kernels):
        raise EvoseedError(f"--kernel {text!r}: expected scalar, lanes or scalar,lanes")
    return kernels


#: ``train``'s real defaults of the options a ``--resume`` refuses (argparse's are None: "not given")
TRAIN_DEFAULTS = {"seed": 1, "replications": 1, "outdir": "."}


def _check_resume_options(args) -> None:
    """``--resume DIR`` with ``-s``, ``-n``, ``--overwrite`` or another ``-d``: refused, as DIR's
    manifest fixes the seeds and the folder (a folder with no readable manifest: that error first)."""
    refused = [option for option, given in (("-s", args.seed is not None), ("-n", args.replications is not None),
                                            ("--overwrite", args.overwrite),
                                            ("-d", args.outdir is not None and not _same_folder(args.outdir, args.resume)))
               if given]
    if refused:
        from evoseed.io.run_folder import RunFolder

        raise EvoseedError(_resume_refusal(refused[0], args, RunFolder(args.resume).read_manifest()))


def _same_folder(a: str, b: str) -> bool:
    return Path(a).resolve() == Path(b).resolve()


def _resume_refusal(option: str, args, manifest: dict) -> str:
    """Why ``option`` cannot apply to ``--resume DIR``, and the command that does what it asked."""
    folder, seed, replications = args.resume, manifest["seed"], manifest["replications"]
    config = Path(folder) / manifest["config"]
    run = f"the run in {folder}: seed {seed}, {replications} replication{'s' if replications > 1 else ''}"
    if option == "-s":
        return f"-s: a resumed run keeps its seeds ({run}); to run another seed use -f {config} -s {args.seed} -d {folder}"
    if option == "-n":
        return (f"-n: a resumed run keeps its replications ({run}); to run more seeds use -f {config} "
                f"-s {seed + replications} -n {args.replications} -d {folder}")
    if option == "--overwrite":
        return (f"--overwrite: a resumed run continues its files and replaces none ({run}); to start it again use "
                f"-f {config} -s {seed} -n {replications} -d {folder} --overwrite")
    return (f"-d {args.outdir}: a resumed run writes into its own folder {folder}; to continue a copy, copy {folder} "
            f"to {args.outdir} and use --resume {args.outdir}")


def _train(args, argv: list[str]) -> int:
    from evoseed.launch.workers import launch_workers, resume_workers
    from evoseed.parallel import launched_by_mpi

    if args.resume is not None:
        _check_resume_options(args)
    for name, value in TRAIN_DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, value)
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


def _es(args, argv: list[str]) -> int:
    """``evoseed es``: evorobotpy2's bin/es.py. Evolution is ``train`` with the output in ``-o`` (the ranks of
    ``-w N`` run ``evoseed es`` again, under mpiexec); ``-p`` is ``test`` of the ``-g`` file of that folder (evorobotpy2's
    bin/evoalgo.py ``test`` joins them), on the config's post-evaluation episodes."""
    if not args.fileini:
        raise EvoseedError("es: give the .ini file with -f FILE (as evorobotpy2's es.py)")
    if args.postevaluate:
        if args.genofile is None:
            raise EvoseedError("es -p: give the genotype with -g FILE (a file of the -o folder, e.g. bestgS1.npy)")
        if args.displayneurons:
            print("evoseed: -d: evoseed has no neuron display; the episodes run without it "
                  "(evoseed render draws an episode)", file=sys.stderr)
        from evoseed.postevaluate import test_genotype

        test_genotype(args.fileini, str(Path(args.folder) / args.genofile), seed=args.seed)
        return 0
    if args.genofile is not None or args.displayneurons:
        raise EvoseedError(f"es: {'-g' if args.genofile is not None else '-d'} goes with -p (post-evaluation)")
    if args.seed == 0:
        raise EvoseedError("es -s 0: evorobotpy2's es.py evolves nothing with seed 0; give -s 1 or more")
    train_args = argparse.Namespace(config=args.fileini, seed=args.seed, replications=args.nreplications,
                                    workers=args.workers, outdir=args.folder, maxmsteps=args.maxmsteps,
                                    max_generations=args.max_generations, quiet=args.quiet, overwrite=args.overwrite,
                                    resume=None)
    return _train(train_args, argv)


if __name__ == "__main__":
    sys.exit(main())
