"""The docstrings' examples run as doctests, and importing a module has no side effects.

The doctests themselves are collected by pytest: ``pyproject.toml`` gives ``--doctest-modules``
and lists the packages in ``testpaths``, so a plain ``pytest`` runs every ``>>>`` example of
``mpc_koopman``, ``solvers`` and ``scenarios`` (``pytest mpc_koopman/edmd.py`` runs one
module's). That imports every module; this file checks that doing so is harmless: no output,
no window, no file written, no exit (``__main__`` modules, which run the CLI, are skipped, as
pytest's doctest collection skips them). pygame's own greeting on import is hidden with
``PYGAME_HIDE_SUPPORT_PROMPT``, as the CLI hides it.
"""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mpc_koopman", "solvers", "scenarios")

PROBE = r"""
import contextlib, importlib, io, json, os, sys
os.environ.pop("DISPLAY", None)
os.environ.pop("WAYLAND_DISPLAY", None)
os.environ.pop("MPLBACKEND", None)
from pathlib import Path
names, problems = [], []
for top in PACKAGES:  # from the files: pkgutil.walk_packages would import the packages
    for path in sorted(Path(ROOT, top).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
for name in names:
    if name.rpartition(".")[2] == "__main__":
        continue
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            importlib.import_module(name)
    except BaseException as exc:  # SystemExit too
        problems.append(f"{name}: import raised {type(exc).__name__}: {exc}")
    if out.getvalue().strip():
        problems.append(f"{name}: printed {out.getvalue()[:80]!r}")
    if "pygame" in sys.modules:
        import pygame
        if pygame.display.get_init() or pygame.get_init():
            problems.append(f"{name}: initialised pygame (a window may open)")
    if "matplotlib.pyplot" in sys.modules:
        problems.append(f"{name}: imported matplotlib.pyplot (it picks a GUI backend)")
print(json.dumps({"names": names, "problems": problems}))
"""


def test_importing_every_module_has_no_side_effects(tmp_path):
    code = f"PACKAGES = {PACKAGES!r}\nROOT = {str(ROOT)!r}\n" + PROBE
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT), "HOME": str(tmp_path),
           "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert len(result["names"]) > 20, result["names"]  # the walk found the packages
    assert not result["problems"], "\n".join(result["problems"])
    assert [p.name for p in tmp_path.iterdir()] == [], "importing wrote files in the cwd"


def test_the_doctests_are_configured():
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]
    options = options["ini_options"]
    assert "--doctest-modules" in options["addopts"].split()
    assert set(PACKAGES) <= set(options["testpaths"]) and "tests" in options["testpaths"]
