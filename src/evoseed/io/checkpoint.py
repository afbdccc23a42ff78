"""Checkpoints: the whole state of one seed's run, in one atomically written ``.npz`` file.

``checkpointS<seed>.npz`` holds the strategy's state (:meth:`evoseed.es.ESState.to_arrays`: centroid, Adam
moments, generation, steps, bests; or a population strategy's arrays, docs/strategies.md), the generation records so far (:mod:`evoseed.record`), the
config text and the seed: everything a resumed run needs to end bit for bit where an uninterrupted
one would (all randomness is keyed, so there is no generator state to save). No pickles.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import fields
from pathlib import Path

import numpy as np

from evoseed.config import RESUMABLE_KEYS, AdaptConfig, Config, PolicyConfig, parse_config
from evoseed.errors import EvoseedError
from evoseed.io.files import write_bytes_atomic
from evoseed.record import LOG_FIELDS

FORMAT_VERSION = 2

class CheckpointError(EvoseedError):
    """A checkpoint that is missing, unreadable or does not fit the run."""


def save_checkpoint(path: Path, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` and the JSON-able ``meta`` into one .npz, atomically (no pickles)."""
    buffer = io.BytesIO()
    payload = {k: np.asarray(v) for k, v in arrays.items() if v is not None}
    meta = dict(meta, format_version=FORMAT_VERSION)
    payload["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(buffer, **payload)
    write_bytes_atomic(path, buffer.getvalue())


#: Arrays every checkpoint holds, and the meta keys a resumed run reads. A strategy's own arrays are
#: listed in meta ``checkpoint_arrays`` (:class:`evoseed.es.population.PopulationState`); a checkpoint
#: without that list is OpenAI-ES's, whose own arrays are Adam's m and v.
REQUIRED_ARRAYS = ("centroid", "log")
OPENAI_ES_ARRAYS = ("m", "v")
REQUIRED_META = ("seed", "generation", "steps", "best_fitness", "best_gen_fitness", "finished", "config_ini")


def load_checkpoint(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a checkpoint, every part checked: a damaged file is one clear error."""
    path = Path(path)

    def bad(why: str) -> CheckpointError:
        return CheckpointError(f"{path}: unreadable checkpoint ({why})")

    try:
        with np.load(path, allow_pickle=False) as data:
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise bad("a single .npy array, not an evoseed .npz checkpoint")
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint") from None
    except CheckpointError:
        raise
    except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile) as err:
        raise bad(str(err).splitlines()[0][:80] if str(err) else type(err).__name__) from None
    if "meta_json" not in arrays:
        raise bad("no meta_json")
    try:
        meta = json.loads(arrays.pop("meta_json").tobytes().decode())
    except (UnicodeDecodeError, ValueError) as err:
        raise bad(f"meta_json: {err}") from None
    if not isinstance(meta, dict):
        raise bad("meta_json is not an object")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(f"{path}: checkpoint format {meta.get('format_version')} (this evoseed reads "
                              f"format {FORMAT_VERSION})")
    strategy_arrays = meta.get("checkpoint_arrays", OPENAI_ES_ARRAYS)
    if not isinstance(strategy_arrays, list | tuple) or not all(isinstance(k, str) for k in strategy_arrays):
        raise bad("checkpoint_arrays is not a list of names")
    missing = [k for k in REQUIRED_META if k not in meta] + [k for k in (*REQUIRED_ARRAYS, *strategy_arrays)
                                                             if k not in arrays]
    if missing:
        raise bad(f"missing {', '.join(missing)}")
    if not isinstance(meta["config_ini"], str):
        raise bad("config_ini is not text")
    n = arrays["centroid"].shape
    for name in ("m", "v", "best_params", "best_gen_params"):
        if name in arrays and arrays[name].shape != n:
            raise bad(f"{name} has shape {arrays[name].shape}, the centroid {n}")
    if arrays["log"].ndim == 2 and arrays["log"].shape[1] == len(LOG_FIELDS) - 1:  # before weight_size was logged
        log = arrays["log"]
        arrays["log"] = np.concatenate([log, np.full((len(log), 1), np.nan)], axis=1)
    if arrays["log"].ndim != 2 or arrays["log"].shape[1] != len(LOG_FIELDS):
        raise bad(f"log has shape {arrays['log'].shape}, expected (generations, {len(LOG_FIELDS)})")
    return meta, arrays


def run_changing_differences(old: Config, new: Config) -> list[str]:
    """``[SECTION] key: old -> new`` for every key that differs and may not change on resume."""
    out = [] if old.dialect == new.dialect else [f"the file's dialect: {old.dialect} -> {new.dialect}"]
    for section, cls in (("ADAPT", AdaptConfig), ("POLICY", PolicyConfig)):
        a, b = getattr(old, section.lower()), getattr(new, section.lower())
        for f in fields(cls):
            if getattr(a, f.name) != getattr(b, f.name) and not f.metadata["resumable"]:
                key = f.metadata.get("ini") or f.name
                out.append(f"[{section}] {key}: {getattr(a, f.name)!r} -> {getattr(b, f.name)!r}")
    return out


def check_compatible(run: Path, saved_ini: str, config: Config) -> None:
    """Refuse to resume the run stored in ``run`` under ``config`` if that would change the run,
    naming ``config``'s file and the keys."""
    blocking = run_changing_differences(parse_config(saved_ini, source=str(run)), config)
    if blocking:
        raise CheckpointError(f"{config.path}: would change the run in {run} ({'; '.join(blocking)}); "
                              f"only {', '.join(RESUMABLE_KEYS)} may change on resume")
