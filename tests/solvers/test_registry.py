"""The back end registry: one ``SolverNotFound`` for every name that cannot be used, listing
the installed back ends; each entry builds its class; ``solvers/base.py`` names no back end."""

import ast
import pathlib
import re

import pytest

import solvers
import solvers.registry as reg
from solvers.base import GENERIC_SETTINGS, QPBackend
from solvers.wrapped import generic_names

INSTALLED = solvers.available()
UNKNOWN = ["nope", "OSQP", "daqp ", "cvxpy", "qpsolvers:", "qpsolvers:not-a-solver", ""]


def _listed(message):
    """The back ends a SolverNotFound message lists as installed."""
    return message.split("Installed: ", 1)[1].split(", ")


@pytest.mark.parametrize("call", [solvers.get, solvers.require], ids=["get", "require"])
@pytest.mark.parametrize("name", UNKNOWN)
def test_an_unknown_name_is_solver_not_found_listing_the_installed(call, name):
    with pytest.raises(solvers.SolverNotFound, match=r"is not available") as info:
        call(name)
    assert _listed(str(info.value)) == INSTALLED
    assert isinstance(info.value, LookupError)


@pytest.mark.parametrize("name", sorted(reg.BACKENDS))
def test_an_uninstalled_back_end_is_solver_not_found_saying_how_to_install(monkeypatch, name):
    entry = reg.BACKENDS[name]
    monkeypatch.setattr(reg, "_installed", lambda packages: packages != entry.packages)
    with pytest.raises(solvers.SolverNotFound, match=re.escape(f"`{entry.install}`")) as info:
        solvers.get(name)
    assert name not in _listed(str(info.value))
    assert _listed(str(info.value)) == solvers.available()


@pytest.mark.parametrize("name", INSTALLED)
def test_every_installed_name_is_required_and_built(name):
    solvers.require(name)
    backend = solvers.get(name)
    assert isinstance(backend, QPBackend) and backend.name == name


@pytest.mark.parametrize("name", [n for n in sorted(reg.BACKENDS) if n in INSTALLED])
def test_each_entry_loads_a_back_end_class_that_names_its_generic_settings(name):
    cls = reg.BACKENDS[name].load()
    assert issubclass(cls, QPBackend)
    backend = solvers.get(name)
    tols, iter_name, time_name = backend.generic_names
    assert tols and all(isinstance(t, str) for t in tols) and isinstance(iter_name, str)
    assert time_name is None or isinstance(time_name, str)


OWN_BACKENDS = [n for n in ("osqp", "daqp", "proxqp", "piqp") if n in INSTALLED]


@pytest.mark.parametrize("solver", OWN_BACKENDS)
def test_a_wrapped_solver_with_a_back_end_takes_its_back_ends_names(solver):
    assert generic_names(solver) == type(solvers.get(solver)).generic_names


def test_an_unknown_wrapped_solver_has_no_translation():
    assert generic_names("quadprog") is None


def test_a_name_that_is_not_a_string_is_a_type_error():
    for call in (solvers.get, solvers.require):
        with pytest.raises(TypeError, match="solver name must be a str"):
            call(3)


def _docstrings(tree):
    """The docstring nodes of a module's tree (a string as the first statement of a body)."""
    bodies = [tree, *(n for n in ast.walk(tree)
                      if isinstance(n, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)))]
    return {id(b.body[0].value) for b in bodies
            if b.body and isinstance(b.body[0], ast.Expr)
            and isinstance(b.body[0].value, ast.Constant)}


def test_base_names_no_back_end():
    # the back ends' and their solvers' names as words of string literals (docstrings aside)
    tree = ast.parse(pathlib.Path(solvers.base.__file__).read_text())
    docs = _docstrings(tree)
    words = set(reg.BACKENDS) | {"osqp", "daqp", "proxqp", "piqp", "scs", "clarabel", "highs",
                                 "cvxpy", "qpsolvers"}
    found = {w for node in ast.walk(tree)
             if isinstance(node, ast.Constant) and isinstance(node.value, str)
             and id(node) not in docs
             for w in re.findall(r"[\w:-]+", node.value.lower())}
    assert not (found & words)
    assert set(GENERIC_SETTINGS) == {"tol", "max_iter", "time_limit"}
