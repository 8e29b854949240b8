"""The layer table of docs/architecture.md, enforced on every module's imports (parsed, not run).

A module imports only from its own layer and the layers above it; imports under
``if TYPE_CHECKING:`` are type hints and do not count. Besides the table: a front module
(the command line, the user's skills, the plots, the benchmarks) imports from an experiment
module only its entry point (what ``compliant reproduce`` and ``compliant bench`` call), and
an experiment imports from another experiment only its entry point, unless both are parts of
the same experiment. What a run reports (``Claim``, ``ExperimentResult``, ``void_claims``) lives
in ``compliant.results``, beside the numerics.

Two rules of the house's shape besides the layers: no import circles — every import counts
here, at module level, inside a function or under ``if TYPE_CHECKING:`` — and no module over
:data:`MAX_LINES` lines.
"""

from __future__ import annotations

import ast
import re
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "compliant"

#: Layers from the top (importable by all below) to the bottom, as in docs/architecture.md.
LAYERS = (
    "numerics",
    "data",
    "models",
    "gains",
    "control",
    "policies",
    "learning",
    "simulation",
    "experiments",
    "front",
)
#: First component of a module under ``compliant`` → its layer (``progress`` is a utility
#: beside the numerics: it writes to a terminal only, and any layer may import it).
PACKAGE_LAYER = {
    "checks": "numerics",
    "gaussian": "numerics",
    "linalg": "numerics",
    "linalg_kernel": "numerics",
    "kernel_cache": "numerics",
    "manifolds": "numerics",
    "progress": "numerics",
    "results": "numerics",
    "safety": "numerics",
    "data": "data",
    "models": "models",
    "gains": "gains",
    "control": "control",
    "policies": "policies",
    "learn": "learning",
    "sim": "simulation",
    "experiments": "experiments",
    "cli": "front",
    "skills": "front",
    "export": "front",
    "report": "front",
    "plots": "front",
    "parallel": "front",
    "video": "front",
    "__main__": "front",
    "__init__": "front",  # the package root gathers the public API of every layer
}
#: What ``compliant reproduce`` and ``compliant bench`` call, per experiment module.
ENTRY_POINTS = {
    "compliant.experiments.transport": {"run_transport"},
    "compliant.experiments.tray": {"run_tray"},
    "compliant.experiments.stiffness": {"run_stiffness"},
    "compliant.experiments.nullspace": {"run_nullspace"},
    "compliant.experiments.lasa": {"run_lasa"},
}
#: Experiment module → the experiment it is part of (the report's halves on the arm; the
#: null-space experiment's learning loop and its metrics and claims).
EXPERIMENT_OF = {
    "compliant.experiments.arm_stiffness": "stiffness",
    "compliant.experiments.nullspace_learning": "nullspace",
    "compliant.experiments.nullspace_claims": "nullspace",
    # The transport where orientation matters (issue 22, §5): its rotational trade-off is
    # judged by the transport's own Pareto test.
    "compliant.experiments.tray": "transport",
    "compliant.experiments.transport_arm": "transport",
}
#: Known departures, (importer, imported module, name), each to go with the move it names.
DEPARTURES = {
    # The LASA benchmark times the experiment's own SEDS and LPV-DS settings, K rules and shape
    # split; they move below the experiments with the LASA settings (not part of this change).
    ("benchmarks.bench_lasa", "compliant.experiments.lasa", "DEFAULT_K_RULES"),
    ("benchmarks.bench_lasa", "compliant.experiments.lasa", "LPVDS_SETTINGS"),
    ("benchmarks.bench_lasa", "compliant.experiments.lasa", "MAX_COMPONENTS"),
    ("benchmarks.bench_lasa", "compliant.experiments.lasa", "SEDS_SETTINGS"),
    ("benchmarks.bench_lasa", "compliant.experiments.lasa", "shape_split"),
    # The partner sweep rebuilds the transport experiment's quick reproductions and judges
    # them by its own partner claims (issue 20); they move below the experiments with the
    # transport settings (not part of this change).
    *(
        ("benchmarks.sweep_partner_follower", "compliant.experiments.transport", name)
        for name in (
            "OUTPACED",
            "PARTNER_VARIATIONS",
            "TransportSettings",
            "extrapolation_poses",
            "partner_claims",
        )
    ),
}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> str:
    """The layer of ``compliant...`` or ``benchmarks...`` (benchmarks are front)."""
    parts = module.split(".")
    if parts[0] == "benchmarks":
        return "front"
    if parts[0] != "compliant":
        raise ValueError(f"module: expected compliant.* or benchmarks.*, got {module!r}")
    return PACKAGE_LAYER[parts[1] if len(parts) > 1 else "__init__"]


def _experiment(module: str) -> str:
    return EXPERIMENT_OF.get(module, module.rsplit(".", 1)[-1])


def _type_checking_only(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def run_time_imports(tree: ast.AST, importer: str, is_package: bool, hints: bool = False):
    """(imported module, name or None) of every import executed at run time (any depth); with
    ``hints``, those under ``if TYPE_CHECKING:`` too."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if not hints and isinstance(node, ast.If) and _type_checking_only(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, None
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the importer's package
                package = importer.split(".")
                package = package if is_package else package[:-1]
                package = package[: len(package) - node.level + 1]
                base = ".".join(package + ([base] if base else []))
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                is_module = (ROOT / Path(*sub.split("."))).with_suffix(".py").exists() or (
                    ROOT / Path(*sub.split("."))
                ).is_dir()
                # `from compliant import gaussian` imports the module compliant.gaussian.
                yield (sub, None) if is_module else (base, alias.name)
        stack.extend(ast.iter_child_nodes(node))


def violations(importer: str, source: str, is_package: bool = False) -> list[str]:
    """What in ``source`` (the text of module ``importer``) the layer rules forbid."""
    own = layer_of(importer)
    tree = ast.parse(source, filename=importer)
    found = []
    for target, name in run_time_imports(tree, importer, is_package):
        if not target.startswith("compliant"):
            continue
        if (importer, target, name) in DEPARTURES:
            continue
        theirs = layer_of(target)
        what = f"{importer} imports {target}" + (f".{name}" if name else "")
        if LAYERS.index(theirs) > LAYERS.index(own):
            found.append(f"{what}: {theirs} is below {own}")
        elif theirs == "experiments":
            same = own == "experiments" and _experiment(target) == _experiment(importer)
            if not same and name not in ENTRY_POINTS.get(target, ()):
                entry = ", ".join(sorted(ENTRY_POINTS.get(target, ()))) or "none"
                found.append(f"{what}: an experiment's internals (its entry points: {entry})")
    return found


SOURCES = sorted(PACKAGE.rglob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py"))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_imports_only_from_its_own_layer_or_above(path):
    source = path.read_text(encoding="utf-8")
    assert violations(module_name(path), source, path.name == "__init__.py") == []


@pytest.mark.parametrize(
    "importer, source, message",
    [
        (
            "compliant.plots.nullspace",
            "from compliant.experiments.nullspace import POST_XY\n",
            "an experiment's internals",
        ),
        (
            "benchmarks.bench_arm_loop",
            "from compliant.experiments.arm_stiffness import StiffnessPolicy\n",
            "an experiment's internals",
        ),
        ("compliant.policies.stiffness", "from compliant.sim.arm import MujocoArm\n", "below"),
        ("compliant.models.seds", "import compliant.control\n", "control is below models"),
        ("compliant.sim.arm", "from compliant import skills\n", "front is below simulation"),
        (
            "compliant.experiments.nullspace",
            "from compliant.experiments.arm_stiffness import arm_claims\n",
            "an experiment's internals",
        ),
        ("compliant.skills", "from compliant.experiments import void_claims\n", "internals"),
    ],
)
def test_layer_check_reports_a_forbidden_import(importer, source, message):
    found = violations(importer, source)
    assert len(found) == 1 and message in found[0], found


def test_layer_check_ignores_type_hints_and_allows_entry_points():
    tree = ast.parse(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n"
        "    from compliant.sim.transport import Pose\n"
        "def f():\n"
        "    from compliant.experiments.stiffness import run_stiffness\n"
    )
    imports = list(run_time_imports(tree, "compliant.cli", False))
    assert ("compliant.sim.transport", "Pose") not in imports
    assert ("compliant.experiments.stiffness", "run_stiffness") in imports
    hints = "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import compliant.sim\n"
    assert violations("compliant.policies.transport", hints) == []


# ------------------------------------------------------------------------------------ circles
def import_graph(sources: dict[str, tuple[str, bool]]) -> dict[str, set[str]]:
    """Module → the modules of ``sources`` it imports anywhere (a function's body and
    ``TYPE_CHECKING`` blocks included). ``sources`` maps a module to (its text, is_package).

    ``from compliant.models import GMM`` is an import of ``compliant.models`` (its
    ``__init__``); the parent packages Python runs on the way to a module are not counted,
    or every package whose ``__init__`` hands on its modules' names would be a circle.
    """
    graph = {}
    for importer, (source, is_package) in sources.items():
        tree = ast.parse(source, filename=importer)
        targets = {t for t, _ in run_time_imports(tree, importer, is_package, hints=True)}
        graph[importer] = {t for t in targets if t in sources}
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected components of more than one
    module, or of one that imports itself (Tarjan's algorithm), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _house() -> dict[str, tuple[str, bool]]:
    return {
        module_name(p): (p.read_text(encoding="utf-8"), p.name == "__init__.py") for p in SOURCES
    }


def test_no_module_imports_itself_back_through_any_import():
    graph = import_graph(_house())
    ties = [[f"{a} -> {b}" for a in c for b in sorted(graph[a]) if b in c] for c in circles(graph)]
    assert ties == []


@pytest.mark.parametrize(
    "second",
    [
        "from compliant.models.gmm import GMM\n",
        "def regress():\n    from compliant.models.gmm import GMM\n",
        "import typing\nif typing.TYPE_CHECKING:\n    from compliant.models import gmm\n",
    ],
    ids=["module level", "inside a function", "type hint"],
)
def test_circle_check_finds_a_circle_through_any_kind_of_import(second):
    sources = {
        "compliant.models.gmm": ("def regress():\n    from .gmr import GMR\n", False),
        "compliant.models.gmr": (second, False),
        "compliant.models.em": ("from compliant.models.gmm import GMM\n", False),
    }
    assert circles(import_graph(sources)) == [["compliant.models.gmm", "compliant.models.gmr"]]


def test_circle_check_does_not_count_the_packages_on_the_way():
    # compliant.models's __init__ hands on GMM; gmm.py importing a sibling runs that
    # __init__ first, which is no circle of the code's own.
    sources = {
        "compliant.models": ("from compliant.models.gmm import GMM\n", True),
        "compliant.models.gmm": ("from compliant.models.gmr import GMR\n", False),
        "compliant.models.gmr": ("import numpy\n", False),
    }
    assert circles(import_graph(sources)) == []


# --------------------------------------------------------------------------------------- size
#: The most lines a module may have.
MAX_LINES = 1000
#: Modules over :data:`MAX_LINES` that are being split elsewhere, each to go when that lands.
OVERSIZE: set[str] = set()


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_is_at_most_max_lines_long(path):
    name = path.relative_to(ROOT).as_posix()
    if name not in OVERSIZE:
        assert _lines(path) <= MAX_LINES


def test_oversize_list_names_only_modules_still_over_the_limit():
    stale = [
        n for n in sorted(OVERSIZE) if not (ROOT / n).exists() or _lines(ROOT / n) <= MAX_LINES
    ]
    assert stale == []


# ----------------------------------------------------------------------------- the front
#: The most lines of code (its docstring not counted) a function of ``compliant/skills.py``,
#: what a user calls, may have: the work is done in the layers below.
MAX_SKILL_FUNCTION_LINES = 40
#: Functions of ``compliant/skills.py`` over that bound, each with the work it waits for.
LONG_SKILL_FUNCTIONS = {
    # The fits are being extended by the pose work (fit_quaternion_dmp beside fit_dmp); the
    # SEDS fit moves below the front after it has landed.
    "fit_seds",
}
SKILLS = PACKAGE / "skills.py"


def _code_lines(function: ast.FunctionDef) -> int:
    body = function.body
    doc = (
        body[0]
        if isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
        else None
    )
    lines = function.end_lineno - function.lineno + 1
    return lines - (doc.end_lineno - doc.lineno + 1 if doc is not None else 0)


def _functions(tree: ast.AST) -> dict[str, ast.FunctionDef]:
    return {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def long_functions(source: str, bound: int) -> dict[str, int]:
    """The functions of ``source`` with more than ``bound`` lines of code, and their lines."""
    found = {n: _code_lines(f) for n, f in _functions(ast.parse(source)).items()}
    return {n: k for n, k in found.items() if k > bound}


def calls_back(source: str, entry: str) -> list[str]:
    """The functions of ``source`` that ``entry`` (a function of it) calls, directly or
    through another one of them: each a step of a run back into the module it started in."""
    functions = _functions(ast.parse(source))
    seen, todo = set(), [entry]
    while todo:
        for node in ast.walk(functions[todo.pop()]):
            name = node.id if isinstance(node, ast.Name) else None
            if name in functions and name != entry and name not in seen:
                seen.add(name)
                todo.append(name)
    return sorted(seen)


def test_functions_of_the_skills_front_are_short():
    long = long_functions(SKILLS.read_text(encoding="utf-8"), MAX_SKILL_FUNCTION_LINES)
    assert sorted(set(long) - LONG_SKILL_FUNCTIONS) == []
    assert sorted(LONG_SKILL_FUNCTIONS - set(long)) == []  # an exception that is no longer one


@pytest.mark.parametrize("entry", ["run_seds_on_arm", "run_tpgmm_on_arm"])
def test_a_skill_run_goes_down_and_never_comes_back_to_the_front(entry):
    """A run started in skills.py is handed to the layers below in one call: it calls no other
    function of skills.py (each would be a climb back to the front) and skills.py imports
    nothing of the front, whose modules import it."""
    source = SKILLS.read_text(encoding="utf-8")
    assert calls_back(source, entry) == []
    front = [
        t
        for t, _ in run_time_imports(ast.parse(source), "compliant.skills", False, hints=True)
        if t.startswith("compliant") and layer_of(t) == "front"
    ]
    assert front == []


def test_the_checks_of_the_skills_front_find_a_long_run_that_climbs_back():
    # The shape of run_seds_on_arm before it went down: 52 lines of code, and helpers of its own
    # module called on the way (one through another).
    body = "".join(f"    x{i} = {i}\n" for i in range(50))
    source = (
        "def _arm_run():\n    return _reachable()\n"
        "def _reachable():\n    return 1\n"
        f'def run_seds_on_arm():\n    """Doc."""\n{body}    return _arm_run()\n'
    )
    assert long_functions(source, MAX_SKILL_FUNCTION_LINES) == {"run_seds_on_arm": 52}
    assert calls_back(source, "run_seds_on_arm") == ["_arm_run", "_reachable"]
    assert calls_back("from m import f\ndef run():\n    return f()\n", "run") == []


# ----------------------------------------------------------------------------- module list
def listed_modules(text: str) -> list[str]:
    """The modules the module list of docs/architecture.md gives a line
    (``- `compliant/...py` — what it holds``)."""
    return re.findall(r"^- `(compliant/[\w/]+\.py)` — \S", text, flags=re.MULTILINE)


def test_architecture_gives_every_module_one_line():
    listed = listed_modules((ROOT / "docs" / "architecture.md").read_text(encoding="utf-8"))
    present = {p.relative_to(ROOT).as_posix() for p in PACKAGE.rglob("*.py")}
    assert sorted(present - set(listed)) == []  # modules without a line
    assert sorted(set(listed) - present) == []  # lines of modules that are gone
    assert [m for m, n in Counter(listed).items() if n > 1] == []
