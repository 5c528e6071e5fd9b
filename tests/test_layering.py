"""The layers of DESIGN.md, read from the source files' imports with :mod:`ast`.

::

    mpc_koopman/cli/                        10  parsing and printing; the composition root
    mpc_koopman/app/, serve/, benchmarks/    9  the pygame and browser front ends; the benches
    mpc_koopman/session/                     8  a participant's session, for any front end
    mpc_koopman/study/                       7  protocol, runner, sweeps, measures, statistics
    mpc_koopman/rollout/                     6  the flying engine, records, demonstrations
    mpc_koopman/pilots/                      5  synthetic pilots
    scenarios/                             4.7  physical systems; core and public names only
    mpc_koopman (its __init__, _compat)    4.5  the public names
    mpc_koopman/shared/                      4  gates, the safety filter, SharedController
    mpc_koopman/control/                     3  LQR, the MPC engine
    mpc_koopman/models/                      2  bases, EDMD, linear and lifted models
    mpc_koopman/core/                        1  errors, validation, registry, io, task
    solvers/                                 0  QP back ends; import nothing of ours

Rules, each reported as ``file:line``:

- ``solvers-imports-ours``: a file of ``solvers/`` imports ``mpc_koopman`` or ``scenarios``;
- ``scenarios-outside-cli``: a file of ``mpc_koopman`` outside ``cli/``, or of ``solvers/``,
  imports ``scenarios``;
- ``scenarios-private-name``: a file of ``scenarios/`` uses a module or a name of
  ``mpc_koopman`` that starts with ``_`` (``__dunder__`` names are public), in an import or
  as an attribute of a name an import bound;
- ``upward``: an import that points up the layers (a lower number imports a higher one);
  imports within one layer are free, and ``app`` and ``benchmarks`` share a layer;
- ``front-end-flies-trial``: a front end (``app``, ``serve``, ``cli``) imports what flies a
  trial (``rollout``, ``study.trial``, ``study.runner``): front ends drive the session engine
  (``mpc_koopman.session``) and never re-implement a trial;
- ``circle``: modules that import each other, directly or through others (any import counts,
  so a lazy import inside a function does not hide a circle).

Every import counts: at module level or inside a function (lazy), absolute or relative
(``from ..study import x`` resolved against the file's package), and
``importlib.import_module("...")`` / ``__import__("...")`` with a literal name or an f-string
whose leading part is literal (``f"scenarios.{name}"`` imports ``scenarios``;
``{__package__}`` and ``{__name__}`` are resolved).
"""

import ast
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mpc_koopman", "solvers", "scenarios")
RANK = {"solvers": 0, "core": 1, "models": 2, "control": 3, "shared": 4, "api": 4.5,
        "scenarios": 4.7, "pilots": 5, "rollout": 6, "study": 7, "session": 8, "app": 9,
        "serve": 9, "benchmarks": 9, "cli": 10}
#: the front ends, and the modules that fly trials, which they reach only through session/
FRONT_ENDS = ("app", "serve", "cli")
TRIAL_FLYING = ("mpc_koopman.rollout", "mpc_koopman.study.trial", "mpc_koopman.study.runner")
#: the subpackages of mpc_koopman that are layers (the rest of it is the "api" layer)
SUBPACKAGES = tuple(k for k in RANK if k not in ("solvers", "api", "scenarios"))


@dataclass(frozen=True, order=True)
class Violation:
    path: str  # relative to the scanned root, with "/"
    line: int
    rule: str
    message: str

    def __str__(self):
        return f"{self.path}:{self.line}: [{self.rule}] {self.message}"


def module_name(root, path):
    """``(module, package)`` of the file ``path`` under ``root``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
        return ".".join(parts), ".".join(parts)
    return ".".join(parts), ".".join(parts[:-1])


def layer(module):
    """The layer of a dotted module (or module.name) of ours, or None when not ours."""
    parts = module.split(".")
    if parts[0] in ("solvers", "scenarios"):
        return parts[0]
    if parts[0] != "mpc_koopman":
        return None
    if len(parts) > 1 and parts[1] in SUBPACKAGES:
        return parts[1]
    return "api"


def is_private(part):
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _resolve_relative(level, module, package, path):
    base = package.split(".") if package else []
    drop = level - 1
    if drop >= len(base):
        raise ValueError(f"{path}: relative import beyond the top-level package")
    return ".".join(base[: len(base) - drop] + ([module] if module else []))


def _literal_module(node, module, package):
    """The module named by the first argument of an import_module/__import__ call: a literal
    string, or the literal head of an f-string (cut at the last complete component)."""
    if not node.args:
        return None
    arg = node.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if not isinstance(arg, ast.JoinedStr):
        return None
    text = ""
    for part in arg.values:
        if isinstance(part, ast.Constant):
            text += part.value
        elif (isinstance(part, ast.FormattedValue) and isinstance(part.value, ast.Name)
              and part.value.id in ("__package__", "__name__")):
            text += package if part.value.id == "__package__" else module
        else:
            return text.rpartition(".")[0] or None
    return text


def _is_literal(node):
    return isinstance(node.args[0], ast.Constant)


def _is_dynamic_import(node):
    f = node.func
    return (isinstance(f, ast.Name) and f.id in ("__import__", "import_module")) or (
        isinstance(f, ast.Attribute) and f.attr == "import_module"
    )


def imports(tree, module, package, path):
    """``(line, dotted, bound)`` for every import in ``tree``: ``dotted`` the module imported
    (``module.name`` for each name of a ``from`` import, so ``from . import study`` is
    ``mpc_koopman.study``), ``bound`` the local name the import binds, or None."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                local = a.asname or a.name.split(".")[0]
                out.append((node.lineno, a.name, (local, a.name if a.asname else local)))
        elif isinstance(node, ast.ImportFrom):
            target = node.module or ""
            if node.level:
                target = _resolve_relative(node.level, node.module, package, path)
            for a in node.names:
                if a.name == "*":
                    out.append((node.lineno, target, None))
                else:
                    dotted = f"{target}.{a.name}"
                    out.append((node.lineno, dotted, (a.asname or a.name, dotted)))
        elif isinstance(node, ast.Call) and _is_dynamic_import(node):
            target = _literal_module(node, module, package)
            if target and not target.startswith("."):
                # bound False: only the head of the name is known (an f-string), so the
                # import counts for the layers but is no edge of the module graph
                out.append((node.lineno, target, None if _is_literal(node) else False))
    return out


def check_tree(root):
    """Every violation of the rules above in the packages under ``root``, sorted."""
    root = Path(root)
    found = []
    for top in PACKAGES:
        for path in sorted((root / top).rglob("*.py")):
            found += check_file(root, path)
    return sorted(found + circles(root))


def import_graph(root):
    """``{module: {module it imports: first line}}`` over our files; an import of
    ``a.b.name`` is an edge to the longest prefix that is one of our modules."""
    files = {module_name(root, p)[0]: p for top in PACKAGES for p in (root / top).rglob("*.py")}
    graph = {}
    for module, path in files.items():
        package = module_name(root, path)[1]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        edges = graph.setdefault(module, {})
        for line, target, bound in imports(tree, module, package, path):
            if bound is False:
                continue
            parts = target.split(".")
            for k in range(len(parts), 0, -1):
                name = ".".join(parts[:k])
                if name in files:
                    if name != module:
                        edges.setdefault(name, line)
                    break
    return files, graph


def circles(root):
    """One ``circle`` violation per strongly connected set of modules (Tarjan's algorithm)."""
    files, graph = import_graph(root)
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                first = min(group)
                rel = files[first].relative_to(root).as_posix()
                line = min(graph[first][w] for w in group if w in graph[first])
                found.append(Violation(rel, line, "circle",
                                       "modules import each other: " + " -> ".join(sorted(group))))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def check_file(root, path):
    module, package = module_name(root, path)
    here = layer(module)
    rel = path.relative_to(root).as_posix()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []

    def report(line, rule, message):
        found.append(Violation(rel, line, rule, message))

    ours_bound = {}
    for line, target, bound in imports(tree, module, package, path):
        there = layer(target)
        if there is None:
            continue
        if here == "solvers":
            if there != "solvers":
                report(line, "solvers-imports-ours", f"solvers/ imports {target}")
            continue
        if there == "scenarios" and here not in ("cli", "scenarios"):
            report(line, "scenarios-outside-cli", f"{module} ({here}) imports {target}")
            continue
        if here == "scenarios" and target.split(".")[0] == "mpc_koopman":
            private = [p for p in target.split(".") if is_private(p)]
            if private:
                report(line, "scenarios-private-name",
                       f"scenarios use the private {private[0]!r} of {target}")
            if bound:
                ours_bound[bound[0]] = bound[1]
        if here in FRONT_ENDS and any(target == m or target.startswith(m + ".")
                                      for m in TRIAL_FLYING):
            report(line, "front-end-flies-trial",
                   f"{module} ({here}) imports {target}: a front end drives the session engine")
        if RANK[there] > RANK[here]:
            report(line, "upward", f"{module} ({here}) imports {target} ({there})")
    if here == "scenarios" and ours_bound:
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in ours_bound and is_private(node.attr)):
                report(node.lineno, "scenarios-private-name",
                       f"scenarios use the private {node.attr!r} of {ours_bound[node.value.id]}")
    return found


# ---- the project's tree --------------------------------------------------------------------


def test_the_tree_keeps_the_layers():
    violations = check_tree(ROOT)
    assert not violations, "layering violations:\n" + "\n".join(map(str, violations))


def test_the_checker_reads_every_package():
    """The scan sees the packages it is meant to (an empty scan would pass vacuously)."""
    for top in PACKAGES:
        files = list((ROOT / top).rglob("*.py"))
        assert files, top
        for path in files:
            assert layer(module_name(ROOT, path)[0]) is not None, path
    # the CLI's lazy import of the scenarios is seen (and allowed)
    cli = ROOT / "mpc_koopman" / "cli" / "__init__.py"
    module, package = module_name(ROOT, cli)
    tree = ast.parse(cli.read_text(encoding="utf-8"))
    targets = {t for _, t, _ in imports(tree, module, package, cli)}
    assert "scenarios" in targets


# ---- the checker on synthetic trees --------------------------------------------------------


def write_tree(root, files):
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text), encoding="utf-8")
    for top in PACKAGES:  # every folder a package
        for folder in [root / top, *(p for p in (root / top).rglob("*") if p.is_dir())]:
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "__init__.py").touch()


CLEAN = {
    "solvers/base.py": "import numpy\nfrom .errors import SolverError\n",
    "solvers/errors.py": "class SolverError(RuntimeError): pass\n",
    "solvers/registry.py": """\
        import importlib
        def get(m):
            return importlib.import_module(f"{__package__}.{m}")
        """,
    "mpc_koopman/__init__.py": "from solvers.base import Status\nfrom . import basis\n",
    "mpc_koopman/basis.py": "from .validation import as_array\n",
    "mpc_koopman/validation.py": "def as_array(x): return x\n",
    "mpc_koopman/rollout/fleet.py": "from .. import basis\nfrom ..pilots import squad\n",
    "mpc_koopman/pilots/squad.py": "from ..validation import as_array\n",
    "mpc_koopman/study/runner.py": "from ..rollout import fleet\nfrom . import protocol\n",
    "mpc_koopman/study/protocol.py": "import solvers\n",
    "mpc_koopman/app/session.py": "from ..session import engine\n",  # programs -> programs
    "mpc_koopman/benchmarks/edmd.py": "from mpc_koopman.models.basis import as_array\n",
    "mpc_koopman/cli/__init__.py": """\
        import importlib
        from ..study import report
        def load(name):
            import scenarios
            return importlib.import_module(f"scenarios.{name}")
        """,
    "scenarios/moon/task.py": """\
        import mpc_koopman.core.validation as v
        from mpc_koopman.core.validation import as_array
        from mpc_koopman import __version__
        x = v.as_array
        """,
}

BROKEN = {
    "solvers/osqp_backend.py": """\
        import numpy
        def f():
            from mpc_koopman.core.errors import ArgumentError
        """,
    "solvers/cvxpy_backend.py": "import scenarios.moon\n",
    "mpc_koopman/mpc.py": """\
        import numpy


        def plan():
            from .study import runner  # lazy, and upward
        """,
    "mpc_koopman/rollout/records.py": "from ..app import session\n",
    "mpc_koopman/pilots/traits.py": """\
        import importlib
        m = importlib.import_module("mpc_koopman.benchmarks.edmd")
        """,
    "mpc_koopman/edmd.py": "from . import basis, study  # study: a program\n",
    "mpc_koopman/study/figures.py": "from ..cli import load\n",
    "mpc_koopman/study/report.py": "import scenarios\n",
    "mpc_koopman/gating.py": "def f():\n    import scenarios.moon.task as t\n",
    "mpc_koopman/models/edmd.py": "from ..control import lqr\n",
    "mpc_koopman/shared/gates.py": "import mpc_koopman\n",  # the public names sit above
    "mpc_koopman/app/loop.py": "from mpc_koopman.rollout import fly\n",
    "mpc_koopman/cli/play.py": "def main():\n    from ..study.trial import record\n",
    "scenarios/moon/env.py": """\
        from mpc_koopman._private import thing
        from mpc_koopman.core.validation import _show
        import mpc_koopman.core.validation as v
        y = v._show
        from mpc_koopman.study import runner
        """,
}


def test_a_clean_synthetic_tree_passes(tmp_path):
    write_tree(tmp_path, CLEAN)
    assert check_tree(tmp_path) == []


def test_the_checker_reports_every_broken_rule(tmp_path):
    write_tree(tmp_path, {**CLEAN, **BROKEN})
    got = {(v.path, v.line, v.rule) for v in check_tree(tmp_path)}
    assert got == {
        ("solvers/osqp_backend.py", 3, "solvers-imports-ours"),
        ("solvers/cvxpy_backend.py", 1, "solvers-imports-ours"),
        ("mpc_koopman/mpc.py", 5, "upward"),
        ("mpc_koopman/rollout/records.py", 1, "upward"),
        ("mpc_koopman/pilots/traits.py", 2, "upward"),
        ("mpc_koopman/edmd.py", 1, "upward"),
        ("mpc_koopman/study/figures.py", 1, "upward"),
        ("mpc_koopman/study/report.py", 1, "scenarios-outside-cli"),
        ("mpc_koopman/gating.py", 2, "scenarios-outside-cli"),
        ("mpc_koopman/models/edmd.py", 1, "upward"),
        ("mpc_koopman/shared/gates.py", 1, "upward"),
        ("scenarios/moon/env.py", 1, "scenarios-private-name"),
        ("scenarios/moon/env.py", 2, "scenarios-private-name"),
        ("scenarios/moon/env.py", 4, "scenarios-private-name"),
        ("scenarios/moon/env.py", 5, "upward"),
        ("mpc_koopman/app/loop.py", 1, "front-end-flies-trial"),
        ("mpc_koopman/cli/play.py", 2, "front-end-flies-trial"),
    }


@pytest.mark.parametrize("name, expected", [
    ("solvers.base", "solvers"),
    ("scenarios.lunar_lander.env", "scenarios"),
    ("mpc_koopman", "api"),
    ("mpc_koopman.MPC", "api"),
    ("mpc_koopman._compat", "api"),
    ("mpc_koopman.core.errors", "core"),
    ("mpc_koopman.models.basis", "models"),
    ("mpc_koopman.control.mpc.ltv", "control"),
    ("mpc_koopman.shared.gates", "shared"),
    ("mpc_koopman.pilots", "pilots"),
    ("mpc_koopman.rollout.fleet", "rollout"),
    ("mpc_koopman.study.runner", "study"),
    ("mpc_koopman.session", "session"),
    ("mpc_koopman.app", "app"),
    ("mpc_koopman.benchmarks.edmd", "benchmarks"),
    ("mpc_koopman.cli.study", "cli"),
    ("numpy.linalg", None),
    ("mpc_koopmanx", None),
])
def test_layer_of_a_module(name, expected):
    assert layer(name) == expected


def test_the_checker_finds_circles_lazy_ones_too(tmp_path):
    write_tree(tmp_path, {**CLEAN,
                          "mpc_koopman/study/a.py": "from . import b\n",
                          "mpc_koopman/study/b.py": "def f():\n    from .c import x\n",
                          "mpc_koopman/study/c.py": "from mpc_koopman.study.a import y\n"})
    got = [(v.path, v.rule, v.message) for v in check_tree(tmp_path)]
    assert got == [("mpc_koopman/study/a.py", "circle", "modules import each other: "
                    "mpc_koopman.study.a -> mpc_koopman.study.b -> mpc_koopman.study.c")]


def test_relative_imports_resolve_against_the_files_package(tmp_path):
    write_tree(tmp_path, {"mpc_koopman/app/x.py": "from ..study import y\nfrom . import z\n",
                          "mpc_koopman/app/__init__.py": "from . import x\n",
                          "mpc_koopman/__init__.py": "from .study.runner import *\n"})
    for rel, want in (("mpc_koopman/app/x.py", {"mpc_koopman.study.y", "mpc_koopman.app.z"}),
                      ("mpc_koopman/app/__init__.py", {"mpc_koopman.app.x"}),
                      ("mpc_koopman/__init__.py", {"mpc_koopman.study.runner"})):
        path = tmp_path / rel
        module, package = module_name(tmp_path, path)
        tree = ast.parse(path.read_text())
        assert {t for _, t, _ in imports(tree, module, package, path)} == want
