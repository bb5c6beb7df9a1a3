"""The import graph: no cycles, and no import from a lower stage to a higher one.

Reads every module's imports with ``ast`` (module-level and the lazy ones inside
functions alike: a lazy import still ties the two modules together) and checks them
against the stage order of ``docs/architecture.md``:

``isgmt_data``: shared foundations ← ``ingest`` ← ``scenes`` ← ``irl`` ← ``synth`` /
``density`` ← ``cli``; ``isgmt_train``: ``sim`` ← ``evaluation`` ← ``social`` ← ``ego`` ←
``experiments`` ← ``cli``. ``isgmt_data`` never imports ``isgmt_train``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("isgmt_data", "isgmt_train")

#: The stages in import order: (name, rank, module prefixes). A module may import its own
#: stage or a stage of lower rank; stages of one rank (synth, density) may not import each
#: other.
STAGES: tuple[tuple[str, int, tuple[str, ...]], ...] = (
    # what every stage of isgmt_data shares: errors, atomic writes, validation,
    # provenance, the behaviour model (rewards) and the car-following law
    ("foundations", 0, ("isgmt_data", "isgmt_data.errors", "isgmt_data._atomic",
                        "isgmt_data._validate", "isgmt_data.provenance", "isgmt_data.behaviour",
                        "isgmt_data.idm", "isgmt_data.shapes", "isgmt_data._pool")),
    ("ingest", 1, ("isgmt_data.ingest",)),
    ("scenes", 2, ("isgmt_data.scenes",)),
    ("irl", 3, ("isgmt_data.irl",)),
    # the realism report reads recordings (ingest) and the conflict geometry (scenes)
    ("realism", 3, ("isgmt_data.realism",)),
    ("synth", 4, ("isgmt_data.synth",)),
    ("density", 4, ("isgmt_data.density",)),
    ("data cli", 5, ("isgmt_data.cli",)),
    # the isgmt_train package root holds the version and the gymnasium registrations
    ("sim", 6, ("isgmt_train", "isgmt_train.sim")),
    ("evaluation", 7, ("isgmt_train.evaluation",)),
    ("social", 8, ("isgmt_train.social",)),
    ("ego", 9, ("isgmt_train.ego",)),
    ("experiments", 10, ("isgmt_train.experiments",)),
    ("train cli", 11, ("isgmt_train.cli",)),
)
STAGE_RANK: dict[str, int] = {name: rank for name, rank, _ in STAGES}
_STAGE_OF_PREFIX: dict[str, str] = {p: name for name, _, prefixes in STAGES for p in prefixes}


def module_name(path: Path) -> str:
    """Dotted module name of a source file under ROOT (``pkg/__init__.py`` -> ``pkg``)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_modules() -> dict[str, Path]:
    """Every module of the two packages, by dotted name."""
    return {
        module_name(p): p
        for pkg in PACKAGES
        for p in sorted((ROOT / pkg).rglob("*.py"))
        if "__pycache__" not in p.parts
    }


def imports_of(name: str, path: Path, known: Iterable[str]) -> set[str]:
    """The project modules that module ``name`` imports (anywhere in its body).

    ``from pkg import x`` counts as an import of ``pkg.x`` when that is a module, else of
    ``pkg`` itself; relative imports are resolved against ``name``.
    """
    known = set(known)
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            # `import a.b.c` of a non-module attribute: keep the longest module prefix
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


def import_graph() -> dict[str, set[str]]:
    """Edges ``importer -> imported`` between the project's modules."""
    mods = source_modules()
    return {name: imports_of(name, path, mods) for name, path in mods.items()}


def stage_of(module: str) -> str:
    """The stage (a name of :data:`STAGES`) that ``module`` belongs to (longest prefix)."""
    parts = module.split(".")
    for k in range(len(parts), 0, -1):
        stage = _STAGE_OF_PREFIX.get(".".join(parts[:k]))
        if stage is not None:
            return stage
    raise KeyError(f"{module}: no stage in STAGES; add its folder to the stage order")


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    """Imports from a lower stage to a higher one, or between two stages of one rank."""
    bad = []
    for src, targets in sorted(graph.items()):
        s_src = stage_of(src)
        for dst in sorted(targets):
            s_dst = stage_of(dst)
            if s_dst != s_src and STAGE_RANK[s_dst] >= STAGE_RANK[s_src]:
                bad.append(f"{src} ({s_src}) imports {dst} ({s_dst})")
    return bad


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph()


def test_the_graph_is_read(graph):
    # guards the checks below against passing on an empty or misread graph
    assert len(graph) > 80
    assert "isgmt_data.density.artifact" in graph["isgmt_data.density"]
    assert any(t.startswith("isgmt_train.sim") for t in graph["isgmt_train.evaluation.estimates"])


def test_every_module_belongs_to_a_stage(graph):
    for module in graph:
        stage_of(module)


def test_isgmt_data_never_imports_isgmt_train(graph):
    bad = [f"{s} -> {t}" for s, ts in graph.items() if s.startswith("isgmt_data")
           for t in ts if t.startswith("isgmt_train")]
    assert not bad, "\n".join(bad)


def test_no_import_from_a_lower_stage_to_a_higher_one(graph):
    bad = layer_violations(graph)
    assert not bad, "\n".join(bad)


def test_no_import_cycles(graph):
    found = cycles(graph)
    assert not found, "\n".join(" <-> ".join(c) for c in found)


def test_the_checks_catch_a_planted_cycle_and_an_upward_import():
    planted = {
        "isgmt_data.ingest.reader": {"isgmt_data.ingest.cache"},
        "isgmt_data.ingest.cache": {"isgmt_data.ingest.reader"},
        "isgmt_data.scenes.scene": {"isgmt_data.irl.partners"},
        "isgmt_data.synth.traffic": {"isgmt_data.density.kde"},
        "isgmt_train.evaluation.rollout": {"isgmt_train.ego.train", "isgmt_train.sim.core"},
    }
    assert cycles(planted) == [["isgmt_data.ingest.cache", "isgmt_data.ingest.reader"]]
    bad = layer_violations(planted)
    assert len(bad) == 3
    assert any("scenes.scene" in b and "irl.partners" in b for b in bad)
    assert any("synth.traffic" in b and "density.kde" in b for b in bad)
    assert any("evaluation.rollout" in b and "ego.train" in b for b in bad)
