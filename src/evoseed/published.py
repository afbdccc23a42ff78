"""evorobotpy's published results, bundled with evoseed (snolfi/evorobotpy, GPL-3: its data, with credit).

``data/evorobotpy/`` holds the double pole's ten runs (``xdpole``) at its top and one folder per other
experiment (``xhopper``, ``xhalfcheetah``, ``xant``, ``xwalker``, ``xhumanoid``, ``xacrobot``,
``xmountaincarcontinuous``): each experiment's ``.ini`` as evorobotpy ships it, its ``bestgS<s>.npy``,
``statS<s>.npy`` and ``S<s>.fit`` (see ``data/evorobotpy/README.md``); ``xpendulum``, ``xdiscrim`` and
``xpredprey`` hold only their ``.ini`` (evoseed runs the first as Pendulum-v1 and refuses the other two).
:func:`run_environment` reads the task of any run folder, theirs or evoseed's.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from evoseed.errors import EvoseedError


def published_root() -> Path:
    return Path(str(resources.files("evoseed") / "data" / "evorobotpy"))


def published_dirs() -> list[Path]:
    """Every bundled experiment's folder (the double pole's first)."""
    root = published_root()
    return [root] + sorted(p for p in root.iterdir() if p.is_dir() and any(p.glob("statS*.npy")))


def run_environment(folder: Path) -> str | None:
    """The ``[ADAPT] environment`` of the run in ``folder``: from the config its manifest names,
    else from the folder's only ``.ini`` (evorobotpy keeps its ini beside the results); None if unknown."""
    import configparser
    import json

    candidates = sorted(folder.glob("*.ini"))
    try:
        candidates = [folder / json.loads((folder / "evoseed-run.json").read_text())["config"]]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    if len(candidates) != 1:
        return None
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    try:
        parser.read(candidates[0])
        return parser.get("ADAPT", "environment", fallback=None)
    except (configparser.Error, OSError, UnicodeDecodeError):
        return None


def find_published_dir(environment: str) -> Path | None:
    """The bundled folder of evorobotpy's runs of ``environment``, or None if it published none."""
    return next((f for f in published_dirs() if run_environment(f) == environment), None)


def published_dir(environment: str | None) -> Path:
    """The bundled folder of evorobotpy's runs of ``environment`` (the double pole's when unknown)."""
    if environment is None:
        return published_root()
    folder = find_published_dir(environment)
    if folder is not None:
        return folder
    known = ", ".join(e for e in (run_environment(f) for f in published_dirs()) if e)
    raise EvoseedError(f"--reference: evorobotpy published no runs of {environment} (it did of: {known}); "
                       f"give a folder with --reference DIR")
