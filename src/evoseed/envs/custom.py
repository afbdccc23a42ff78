"""Users' own environment modules: found beside the config first, then on the Python path.

evorobotpy2 (snolfi/evorobotpy2, ``bin/es.py``) runs a custom environment as ``__import__(name).customEnv()``
for an ``[EXP] environment`` name containing "Custom" (its ``bin/envSwingupCustom.py``,
``bin/envBodybrainCustom.py``), from the folder it is started in. evoseed looks for the module
``name`` in the config file's folder first (``<folder>/<name>.py``, or a package ``<folder>/<name>/``),
then on the Python path; :func:`load_module` imports it and :func:`env_class` picks the class.

A module found in the config's folder is imported with that folder first on ``sys.path`` (so that it
can import its own helper modules beside it), the folder taken off again afterwards; it is imported
afresh each time (a module of that name evoseed imported before from another folder is replaced). A
module of the same name that something else imported already (the standard library's ``random``,
say) is refused rather than replaced.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

from evoseed.errors import ConfigError, one_line

#: The class evorobotpy2's custom modules define.
CUSTOM_CLASS = "customEnv"
#: The extra that installs Box2D (evorobotpy2's envBodybrainCustom imports it).
BOX2D_HINT = 'pip install "evoseed[box2d]"'

_FROM_FOLDERS: dict[str, Path] = {}  # module name -> the config folder evoseed imported it from


def is_module_name(name: str) -> bool:
    """Whether ``name`` can name a Python module (dotted identifiers; a Gymnasium id like ``CartPole-v1`` cannot)."""
    return bool(name) and all(part.isidentifier() for part in name.split("."))


def local_file(name: str, folder: Path | None) -> Path | None:
    """``<folder>/<top>.py`` or ``<folder>/<top>/__init__.py`` (``top``: the name's first part), if there."""
    if folder is None:
        return None
    top = name.split(".")[0]
    for candidate in (folder / f"{top}.py", folder / top / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def find_module(name: str, folder: Path | None) -> Path | str | None:
    """Where the module ``name`` would come from: its file in ``folder``, else the Python path's
    (``importlib.util.find_spec``, which runs no code of a top-level module), else None."""
    local = local_file(name, folder)
    if local is not None:
        return local
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):  # a parent package missing or broken
        return None
    if spec is None:
        return None
    return spec.origin or name


def load_module(name: str, folder: Path | None) -> tuple[ModuleType, Path | None]:
    """Import ``name`` from ``folder`` if it is there, else from the Python path; (module, its file in
    ``folder`` or None). A module that is missing, or fails to import, is a one-line
    :class:`ConfigError` naming it (Box2D missing: with the extra that installs it)."""
    local = local_file(name, folder)
    where = f"module {name} ({local})" if local else f"module {name}"
    top = name.split(".")[0]
    try:
        if local is None:
            _forget_folder_import(top)
            return importlib.import_module(name), None
        with _first_on_path(folder):
            _refuse_other_import(top, local)
            _forget_folder_import(top)
            importlib.invalidate_caches()
            module = importlib.import_module(name)
        _FROM_FOLDERS[top] = folder
        return module, local
    except ConfigError:
        raise
    except ModuleNotFoundError as err:
        if local is None and (err.name == name or name.startswith(f"{err.name}.")):
            raise ConfigError(f"no module {name} in {folder or 'the config folder'} or on the Python path") from None
        hint = f" ({BOX2D_HINT})" if err.name == "Box2D" else ""
        raise ConfigError(f"importing {where} failed: {one_line(err)}{hint}") from None
    except BaseException as err:  # noqa: BLE001 - a user's module may raise anything, SystemExit included
        if isinstance(err, KeyboardInterrupt):
            raise
        raise ConfigError(f"importing {where} failed: {type(err).__name__}: {one_line(err)}") from None


def env_class(module: ModuleType, attribute: str):
    """``module.<attribute>`` if it is a class with ``reset`` and ``step`` (an environment class), else None."""
    value = getattr(module, attribute, None)
    if isinstance(value, type) and callable(getattr(value, "reset", None)) and callable(getattr(value, "step", None)):
        return value
    return None


def describe(module: ModuleType, local: Path | None) -> str:
    """The module's name and file, for messages."""
    path = local or getattr(module, "__file__", None)
    return f"{module.__name__} ({path})" if path else module.__name__


def instantiate(cls, label: str):
    """``cls()``; its failure as a one-line :class:`ConfigError` (a missing Box2D: with its extra)."""
    try:
        return cls()
    except ModuleNotFoundError as err:
        hint = f" ({BOX2D_HINT})" if err.name == "Box2D" else ""
        raise ConfigError(f"{label}: {cls.__name__}() failed: {one_line(err)}{hint}") from None
    except Exception as err:  # noqa: BLE001 - a user's constructor may raise anything
        raise ConfigError(f"{label}: {cls.__name__}() failed: {type(err).__name__}: {one_line(err)}") from None


@contextmanager
def _first_on_path(folder: Path):
    entry = str(folder)
    sys.path.insert(0, entry)
    try:
        yield
    finally:
        if entry in sys.path:
            sys.path.remove(entry)


def _refuse_other_import(top: str, local: Path) -> None:
    """Refuse to shadow a module of that name that something other than evoseed's config-folder
    import has loaded already."""
    loaded = sys.modules.get(top)
    if loaded is not None and top not in _FROM_FOLDERS:
        raise ConfigError(f"{local}: a module named {top} is imported already "
                          f"(from {getattr(loaded, '__file__', None) or 'elsewhere'}); rename the file")


def _forget_folder_import(top: str) -> None:
    """Drop the module ``top`` (and its submodules) if evoseed imported it from a config folder, so
    that the next import reads the file it finds now."""
    if _FROM_FOLDERS.pop(top, None) is None:
        return
    for key in [k for k in sys.modules if k == top or k.startswith(top + ".")]:
        del sys.modules[key]
