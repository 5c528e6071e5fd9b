"""The public API is typed: every name in a module's ``__all__`` (and every public method of
a class there) carries annotations, and mypy finds no error in the three packages."""

import importlib
import inspect
import pkgutil

from pathlib import Path

from mypy import api

PACKAGES = ("mpc_koopman", "solvers", "scenarios")
ROOT = Path(__file__).resolve().parents[1]


def _modules():
    for pkg in PACKAGES:
        root = importlib.import_module(pkg)
        yield root
        for info in pkgutil.walk_packages(root.__path__, pkg + "."):
            if not info.name.endswith("__main__"):  # running it is its import
                yield importlib.import_module(info.name)


def _unannotated(func):
    """The parameters (and "return") of ``func`` without an annotation."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin: nothing of ours
        return []
    bad = [p.name for p in sig.parameters.values()
           if p.name not in ("self", "cls") and p.annotation is inspect.Parameter.empty]
    if func.__name__ != "__init__" and sig.return_annotation is inspect.Signature.empty:
        bad.append("return")
    return bad


def _public_callables(module):
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name)
        if getattr(obj, "__module__", None) != module.__name__:
            continue  # re-exported: checked where it is defined
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj):
            for attr, value in vars(obj).items():
                if attr.startswith("_") and attr != "__init__":
                    continue
                if isinstance(value, (classmethod, staticmethod)):
                    value = value.__func__
                if isinstance(value, property):
                    value = value.fget
                # (typing.Protocol gives its classes an __init__ of its own)
                if inspect.isfunction(value) and value.__module__ == module.__name__:
                    yield f"{name}.{attr}", value


def test_every_public_function_and_method_is_annotated():
    missing = [f"{module.__name__}.{qual}({', '.join(bad)})"
               for module in _modules()
               for qual, func in _public_callables(module)
               if (bad := _unannotated(func))]
    assert not missing, f"{len(missing)} public callables lack annotations:\n" + "\n".join(missing)


def test_the_annotation_check_sees_a_missing_annotation():
    def typed(x: int, *, y: str = "") -> int:
        return x

    def untyped(x, y: int):
        return x

    assert _unannotated(typed) == []
    assert _unannotated(untyped) == ["x", "return"]


def test_mypy_finds_no_error(tmp_path):
    out, err, status = api.run(["--config-file", str(ROOT / "pyproject.toml"),
                                "--cache-dir", str(tmp_path / "cache"),
                                *(str(ROOT / pkg) for pkg in PACKAGES)])
    assert status == 0, out + err
