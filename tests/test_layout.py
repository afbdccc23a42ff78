"""The shape of the package: imports run one way, compiled internals stay with the rollouts, nothing
is written twice. Read from the sources with ``ast`` (nothing is imported)."""

import ast
import re
import sys
from collections import defaultdict
from pathlib import Path

from conftest import ROOT

sys.path.insert(0, str(ROOT / "tools"))
import import_graph as _import_graph  # noqa: E402 - the one reader of the package's imports

PACKAGE = ROOT / "src" / "evoseed"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}


GRAPH = _import_graph.read_graph(PACKAGE)  # the evoseed modules each module imports anywhere (lazy ones too)


def test_no_import_cycle():
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(name):
        state[name] = 1
        path.append(name)
        for other in sorted(GRAPH[name]):
            if state.get(other) == 1:
                cycle = path[path.index(other):] + [other]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if other not in state:
                visit(other)
        path.pop()
        state[name] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name)


def test_the_graph_is_real():
    """The reader above sees the imports it should (so that the cycle test cannot pass by reading nothing)."""
    assert "evoseed.evaluation.evaluator" in GRAPH["evoseed.train"] or "evoseed.evaluation" in GRAPH["evoseed.train"]
    assert "evoseed.policies.compiled" in GRAPH["evoseed.rollouts.double_pole"]
    assert "evoseed.policies.codes" in GRAPH["evoseed.config"]
    assert sum(len(v) for v in GRAPH.values()) > 60


def test_only_the_rollouts_use_the_compiled_policy():
    """The compiled policy steps (scalar, and over lanes, which builds on the scalar one's spec) are
    used by the rollouts alone, and by ``policies.ini_policy`` (``from_ini``: one network stepped from Python,
    its spec and buffers kept inside)."""
    compiled = {"evoseed.policies.compiled", "evoseed.policies.lanes"}
    users = sorted(name for name, deps in GRAPH.items() if deps & compiled and name not in compiled)
    others = [name for name in users if name.split(".")[:2] != ["evoseed", "rollouts"]]
    assert users and others == ["evoseed.policies.ini_policy"], users
    assert GRAPH["evoseed.policies.ini_policy"] & compiled == {"evoseed.policies.compiled"}
    assert GRAPH["evoseed.policies.lanes"] & compiled == {"evoseed.policies.compiled"}
    assert "evoseed.policies.lanes" in GRAPH["evoseed.rollouts.lanes"]


def test_one_module_of_elementary_functions():
    """The physics and the networks take sin, cos and exp from evoseed.elementary, never from libm
    (math or numpy), so that every path computes the same numbers (docs/elementary.md)."""
    for name in ("evoseed.envs.physics", "evoseed.policies.networks", "evoseed.policies.compiled",
                 "evoseed.policies.lanes", "evoseed.rollouts.double_pole", "evoseed.rollouts.lanes"):
        source = MODULES[name].read_text()
        assert not re.search(r"\b(math|np|numpy)\.(sin|cos|exp|tanh)\(", source), name
    assert "evoseed.elementary" in GRAPH["evoseed.envs.physics"]
    assert "evoseed.elementary" in GRAPH["evoseed.policies.networks"]


def test_mpi4py_only_in_the_mpi_layer():
    for name, path in MODULES.items():
        if name != "evoseed.parallel.mpi":
            assert not re.search(r"^\s*(from|import) mpi4py", path.read_text(), re.MULTILINE), name


def _code_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, stripped text) of the lines that carry code: no blank lines, comments, imports
    or lone brackets."""
    out = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        text = line.strip()
        if not text or text.startswith(("#", "import ", "from ")) or re.fullmatch(r"[\)\]\}:,]*", text):
            continue
        out.append((number, text))
    return out


def test_no_block_of_four_lines_written_twice():
    """No run of four code lines appears twice in ``src/`` verbatim (the ``duplicates`` tool also
    looks for blocks alike but for names)."""
    seen = defaultdict(list)
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = _code_lines(path)
        for i in range(len(lines) - 3):
            window = tuple(text for _, text in lines[i:i + 4])
            seen[window].append(f"{path.relative_to(PACKAGE)}:{lines[i][0]}")
    repeated = {w: places for w, places in seen.items() if len(places) > 1}
    assert not repeated, "\n".join(f"{places}: {w}" for w, places in list(repeated.items())[:5])


def test_only_the_command_line_imports_the_benchmarks():
    """Measurement lives in ``evoseed.bench``: cli.py is its one user outside it (docs/layout.md)."""
    bench = {name for name in MODULES if name == "evoseed.bench" or name.startswith("evoseed.bench.")}
    users = sorted(name for name, deps in GRAPH.items() if deps & bench and name not in bench)
    assert users == ["evoseed.cli"], users
    assert not [name for name in MODULES if name.rpartition(".")[2].startswith("bench") and name not in bench]


def test_the_oracles_are_for_the_tests_alone():
    """``evoseed.reference`` holds readable oracles the tests hold the fast paths to: nothing in the
    package imports them."""
    oracles = {name for name in MODULES if name.startswith("evoseed.reference")}
    assert oracles >= {"evoseed.reference.openai_es", "evoseed.reference.population", "evoseed.reference.dpnv"}
    assert not sorted(name for name, deps in GRAPH.items() if deps & oracles and name not in oracles)


def test_published_does_not_import_plot():
    assert "evoseed.plot" not in GRAPH["evoseed.published"]


def _environment_after(code: str, first: str = "") -> tuple[dict, dict, str]:
    """(os.environ before, after ``code``, numba's cache folder) in a fresh Python that ran ``first``
    before, NUMBA_CACHE_DIR and NUMBA_CPU_FEATURES unset."""
    import json
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_CPU_FEATURES")}
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE.parent), env.get("PYTHONPATH", "")])
    program = (f"import json, os\n{first}\nbefore = dict(os.environ)\n" + code +
               "\nimport numba\nprint(json.dumps([before, dict(os.environ), numba.config.CACHE_DIR]))")
    out = subprocess.run([sys.executable, "-c", program], env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.splitlines()[-1])


def test_import_evoseed_changes_no_environment_variable():
    """numba's cache folder and CPU features go to ``numba.config``, not to os.environ, whether numba
    is loaded after evoseed (the usual order) or before it; the folder is named after the compiled
    sources' hash."""
    from evoseed import _numba_setup

    for code in ("import evoseed, numba", "import numba, evoseed"):
        before, after, cache_dir = _environment_after(code)
        assert after == before, code
        assert cache_dir == _numba_setup.cache_dir(), code
    # the training's own imports too (threadpoolctl and gymnasium set one variable each when imported)
    before, after, cache_dir = _environment_after("import evoseed.train", first="import threadpoolctl, gymnasium")
    assert after == before and cache_dir == _numba_setup.cache_dir()
