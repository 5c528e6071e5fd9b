"""The import paths of the flat layout (before the layered packages), kept for one release.

``import mpc_koopman.edmd`` still works and gives the module now at
``mpc_koopman.models.edmd`` (the same module object, so classes compare equal), with a
:class:`DeprecationWarning` naming the new path. ``mpc_koopman.basis`` and
``mpc_koopman.gating`` are public names of the design and stay without a warning.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from collections.abc import Sequence

#: old module -> (new module, deprecated)
MOVED: dict[str, tuple[str, bool]] = {
    "mpc_koopman.basis": ("mpc_koopman.models.basis", False),
    "mpc_koopman.gating": ("mpc_koopman.shared.gates", False),
    "mpc_koopman.errors": ("mpc_koopman.core.errors", True),
    "mpc_koopman.validation": ("mpc_koopman.core.validation", True),
    "mpc_koopman.registry": ("mpc_koopman.core.registry", True),
    "mpc_koopman.io": ("mpc_koopman.core.io", True),
    "mpc_koopman.task": ("mpc_koopman.core.task", True),
    "mpc_koopman.edmd": ("mpc_koopman.models.edmd", True),
    "mpc_koopman.linear_model": ("mpc_koopman.models.linear", True),
    "mpc_koopman.lifted": ("mpc_koopman.models.lifted", True),
    "mpc_koopman.lqr": ("mpc_koopman.control.lqr", True),
    "mpc_koopman.mpc": ("mpc_koopman.control.mpc", True),
    "mpc_koopman.relinearized": ("mpc_koopman.control.mpc.ltv", True),
    "mpc_koopman.safety": ("mpc_koopman.shared.safety", True),
    "mpc_koopman.measures": ("mpc_koopman.study.measures", True),
    "mpc_koopman.stats": ("mpc_koopman.study.stats", True),
    "mpc_koopman.power": ("mpc_koopman.study.power", True),
    "mpc_koopman.demonstrations": ("mpc_koopman.rollout.demonstrations", True),
    "mpc_koopman.app.pilot_model": ("mpc_koopman.session.models", True),
}


def new_name(old: str) -> tuple[str, bool] | None:
    """The module an old path now names (a moved package's submodules too), or None."""
    for prefix, (new, deprecated) in MOVED.items():
        if old == prefix or old.startswith(prefix + "."):
            return new + old[len(prefix):], deprecated
    return None


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str, deprecated: bool) -> None:
        self.target, self.deprecated = target, deprecated

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        if self.deprecated:
            warnings.warn(f"{spec.name} is now {self.target}; the old path goes in the next "
                          "release", DeprecationWarning, stacklevel=2)
        module = importlib.import_module(self.target)
        self._own = module.__spec__, module.__loader__
        return module

    def exec_module(self, module: types.ModuleType) -> None:
        # the target is already executed; the import system stamped the alias's spec on it
        # (under the old name), so give it its own back
        module.__spec__, module.__loader__ = self._own


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: types.ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        found = new_name(fullname)
        if found is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias(*found))


def install() -> None:
    """Put the finder first on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
