"""A training run's output folder: its paths, what a fresh run may replace, the config copy, the
manifest, evorobotpy's result files and the checkpoints. Rank 0 alone writes here.

Per seed s: evorobotpy's ``bestS<s>.npy``, ``bestgS<s>.npy``, ``centroidS<s>.npy``, ``statS<s>.npy``
and ``S<s>.fit``, and with ``saveeachg`` its ``S<s>G<g>.npy``, ``S<s>G<g>m.npy``, ``S<s>G<g>v.npy``
(and ``S<s>G<g>n.npy``); evoseed's ``S<s>.csv`` (one row a generation) and ``checkpointS<s>.npz``. Per
folder: a copy of the config and ``evoseed-run.json`` (how the run was started: config copy, first
seed, replications, budget, workers), so that ``evoseed train --resume DIR`` needs nothing else.
A folder may hold several seeds' runs, as in evorobotpy.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from evoseed.config import Config
from evoseed.errors import EvoseedError
from evoseed.io.checkpoint import CheckpointError, check_compatible, load_checkpoint, save_checkpoint
from evoseed.io.files import ensure_output_dir, save_npy_atomic, write_bytes_atomic, write_text_atomic
from evoseed.record import LOG_FIELDS, GenerationRecord, csv_text, stats_array

MANIFEST = "evoseed-run.json"
#: files of seed s that say a run of that seed is in a folder (evorobotpy's, and the checkpoint)
RUN_FILES = ("checkpointS{s}.npz", "statS{s}.npy", "bestgS{s}.npy", "S{s}.fit")
#: every file of seed s a run writes, but the checkpoint (what a resume without one would replace)
RESULT_FILES = ("statS{s}.npy", "bestgS{s}.npy", "bestS{s}.npy", "centroidS{s}.npy", "S{s}.fit", "S{s}.csv")
#: a temporary file :func:`evoseed.io.files.atomic_output` makes for one of seed s's files
_TEMPORARY = re.compile(r"\.(?:checkpointS|statS|bestgS|bestS|centroidS|S)(\d+)(?:G\d+[mvn]?)?\.[A-Za-z0-9_]{8}"
                        r"\.(?:npz|npy|csv|fit)")


class RunFolder:
    def __init__(self, path: str | Path):
        self.path = Path(path)

    def checkpoint_path(self, seed: int) -> Path:
        return self.path / f"checkpointS{seed}.npz"

    def create(self) -> None:
        ensure_output_dir(self.path)

    # -- what a fresh run may do ---------------------------------------------------------------

    def refuse_to_overwrite(self, seed: int, replications: int) -> None:
        """A fresh run must not replace the files of an earlier run of the same seeds (other seeds
        may share the folder, as in evorobotpy)."""
        found = [name.format(s=s) for s in range(seed, seed + replications) for name in RUN_FILES
                 if (self.path / name.format(s=s)).is_file()]
        if found:
            more = f" and {len(found) - 2} more" if len(found) > 2 else ""
            raise EvoseedError(f"-d {self.path}: already holds a run of this seed ({', '.join(found[:2])}{more}); "
                               f"continue it with --resume {self.path}, write to another folder with -d, or "
                               f"replace it with --overwrite")

    def remove_temporary_files(self, seeds: range) -> None:
        """Remove the temporary files a run of these seeds left when it was killed mid-write (its
        lock held: no run of them is writing now)."""
        for path in self.path.glob(".*"):
            match = _TEMPORARY.fullmatch(path.name)
            if match and int(match.group(1)) in seeds and path.is_file():
                path.unlink(missing_ok=True)

    def copy_config(self, config: Config) -> None:
        """Put the config used next to the results (the original bytes, comments included)."""
        self._copy_in(Path(config.path))

    def copy_env_module(self, source: Path) -> None:
        """Put a user's environment module (found beside the config) beside the config's copy, where a
        ``--resume`` without ``-f`` finds it first (evoseed.env_names)."""
        self._copy_in(source)

    def _copy_in(self, source: Path) -> None:
        """``source``'s bytes into the folder under its name (nothing to do if it is that file already)."""
        target = self.path / source.name
        if target.exists() and target.samefile(source):
            return
        write_bytes_atomic(target, source.read_bytes())

    def restore_config(self, manifest: dict, text: str) -> None:
        """Put back the config copy a checkpoint held (the user removed the folder's), saying so."""
        target = self.saved_config_path(manifest)
        write_text_atomic(target, text)
        print(f"evoseed: {target} was gone; put back from the run's checkpoint", flush=True)

    # -- the manifest --------------------------------------------------------------------------

    def write_manifest(self, manifest: dict) -> None:
        write_text_atomic(self.path / MANIFEST, json.dumps(manifest, indent=2) + "\n")

    def read_manifest(self) -> dict:
        path = self.path / MANIFEST
        if not self.path.is_dir():
            raise CheckpointError(f"--resume {self.path}: no such folder")
        if not path.is_file():
            raise CheckpointError(f"--resume {self.path}: no {MANIFEST} there (not a folder evoseed train wrote)")
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise CheckpointError(f"{path}: unreadable ({err})") from None
        kinds = {"config": str, "seed": int, "replications": int}
        if not isinstance(manifest, dict) or any(not isinstance(manifest.get(k), t) for k, t in kinds.items()):
            raise CheckpointError(f"{path}: damaged (expected an object with config (text), seed and "
                                  f"replications (integers))")
        if manifest["seed"] < 0 or manifest["replications"] < 1 or Path(manifest["config"]).name != manifest["config"]:
            raise CheckpointError(f"{path}: damaged (seed {manifest['seed']}, replications "
                                  f"{manifest['replications']}, config {manifest['config']!r})")
        return manifest

    def saved_config_path(self, manifest: dict) -> Path:
        return self.path / manifest["config"]

    # -- results and checkpoints ---------------------------------------------------------------

    def write_results(self, seed: int, state, records: list[GenerationRecord], runtime: float,
                      norms: dict[str, np.ndarray] | None = None, dialect: str = "evorobotpy",
                      budget_steps: int = 0) -> None:
        """evorobotpy's files of seed ``seed`` and the log, each written atomically. With ``norms``
        (``normalize = 1``) each genotype is followed by the [mean, std] it was evaluated with, as
        evorobotpy stores it (the centroid's: its generation's); ``dialect``: the config's, whose statS and
        ``.fit`` layouts are written (evoseed.record)."""
        d = self.path

        def genotype(name, params):
            if norms is None:
                return params
            return np.concatenate([params, norms.get(name, norms["centroid"])])

        if state.best_params is not None:
            save_npy_atomic(d / f"bestS{seed}.npy", genotype("best", state.best_params))
        if state.best_gen_params is not None:
            save_npy_atomic(d / f"bestgS{seed}.npy", genotype("best_gen", state.best_gen_params))
        save_npy_atomic(d / f"centroidS{seed}.npy", genotype("centroid", state.centroid))
        save_npy_atomic(d / f"statS{seed}.npy", stats_array(records, dialect))
        write_text_atomic(d / f"S{seed}.csv", csv_text(records))
        if records:
            write_text_atomic(d / f"S{seed}.fit", records[-1].fit_line(seed, state.centroid, runtime, dialect,
                                                                              budget_steps))

    def write_generation(self, seed: int, state, norm: np.ndarray | None = None) -> None:
        """evorobotpy's ``saveeachg`` files of the generation ``state`` has just completed (bin/salimans.py,
        ``Salimans.run``): ``S<seed>G<gen>.npy`` the centroid after its update (no normalisation appended),
        ``...m.npy`` and ``...v.npy`` Adam's moments, and with ``norm`` (``normalize = 1``) ``...n.npy``, the
        [mean, std] it was evaluated with; each written atomically, into the run folder (evorobotpy: the
        current directory)."""
        stem = self.path / f"S{seed}G{state.generation}"
        arrays = {"": state.centroid, "m": getattr(state, "m", None), "v": getattr(state, "v", None), "n": norm}
        for suffix, array in arrays.items():
            if array is not None:
                save_npy_atomic(f"{stem}{suffix}.npy", array)

    def write_checkpoint(self, seed: int, state, log: np.ndarray, config: Config, runtime: float,
                         finished: bool, noise_mode: str, extra: dict[str, np.ndarray] | None = None) -> None:
        """The whole state of seed ``seed``'s run, atomically; ``log`` the generations' rows
        (:class:`evoseed.record.LogArray`)."""
        scalars, arrays = state.to_arrays()
        source = Path(config.path)
        meta = dict(scalars, seed=seed, finished=finished, runtime=runtime, noise_mode=noise_mode,
                    config_ini=source.read_text() if source.is_file() else config.to_ini())
        log = np.asarray(log, dtype=np.float64).reshape(-1, len(LOG_FIELDS))
        save_checkpoint(self.checkpoint_path(seed), meta, dict(arrays, log=log, **(extra or {})))

    def refuse_resume_without_checkpoint(self, seed: int, config_name: str) -> None:
        """A resume must not start over a seed that has results but no checkpoint to continue from
        (it would replace them): refuse, saying what is there and what the user can do."""
        if self.checkpoint_path(seed).exists():
            return
        found = [name.format(s=seed) for name in RESULT_FILES if (self.path / name.format(s=seed)).is_file()]
        if not found:
            return  # a seed of -n that had not started: it starts now
        generations = _generations_in(self.path / f"statS{seed}.npy")
        held = f"{', '.join(found)}{f'; {generations}' if generations else ''}"
        raise CheckpointError(
            f"--resume {self.path}: seed {seed} has results ({held}) but no checkpointS{seed}.npz to continue from; "
            f"nothing was changed. Put the checkpoint back, or start seed {seed} over with: evoseed train -f "
            f"{self.path / config_name} -s {seed} -d {self.path} --overwrite")

    def saved_config_text(self, manifest: dict) -> tuple[str, bool]:
        """The text of the run's config, and whether it came from a checkpoint: the folder's copy, or
        if that is gone, the copy every checkpoint holds (the first seed's that has one)."""
        copy = self.saved_config_path(manifest)
        if copy.is_file():
            return copy.read_text(), False
        first, count = int(manifest["seed"]), int(manifest["replications"])
        for seed in range(first, first + count):
            if self.checkpoint_path(seed).exists():
                return load_checkpoint(self.checkpoint_path(seed))[0]["config_ini"], True
        raise CheckpointError(f"--resume {self.path}: its config copy {manifest['config']} is gone and no checkpoint "
                              f"holds the config; put the config back as {copy}")

    def read_checkpoint(self, seed: int, config: Config, nparams: int) -> tuple[dict, dict] | None:
        """(meta, arrays) of seed ``seed``'s checkpoint if there is one, checked to fit ``config``
        (same run-defining keys, named if not; same number of parameters); None if there is none."""
        path = self.checkpoint_path(seed)
        if not path.exists():
            return None
        meta, arrays = load_checkpoint(path)
        check_compatible(path, meta["config_ini"], config)
        if arrays["centroid"].shape != (nparams,):
            raise CheckpointError(f"{path}: holds {arrays['centroid'].size} parameters; the config's network has "
                                  f"{nparams}")
        return meta, arrays


def _generations_in(stat_file: Path) -> str:
    """``statS<s>.npy: N generations`` if that file is readable, else an empty string."""
    from evoseed.io.files import load_stats

    try:
        generations = load_stats(stat_file).shape[0]
    except EvoseedError:
        return ""
    return f"{stat_file.name} holds {generations} generations"
