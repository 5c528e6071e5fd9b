"""Golden results: what the code computed when the files under ``tests/data/`` were made.

A refactor that changes behaviour shows here. The files are made by
``python tests/data/make_golden.py`` (see its docstring; regenerate only for an intended
change, and say so), which also holds the procedures both sides run, so the test computes
exactly what was recorded:

- a small lunar-lander study (configuration in ``golden_study.json``): its ``trials.csv``,
  byte for byte;
- EDMD on stored episodes, for each basis spec in ``golden_edmd.npz``: the linearisation
  (A, B, c) at the data mean, to 1e-12;
- MPC on two fixed problems (input box: the condensed form; soft state bounds: the sparse
  form), for every back end: the first input and the planned inputs, to the accuracy the back
  end reached against the stored reference plan (cvxpy + Clarabel at tight tolerances on the
  problem written out independently): ``max(4 * error, 1e-9)``. A back end newer than the
  file is held to the reference within :data:`NEW_BACKEND_TOL`.
"""

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import solvers

DATA = Path(__file__).resolve().parent / "data"
NEW_BACKEND_TOL = 1e-5


def _load_maker():
    spec = importlib.util.spec_from_file_location("make_golden", DATA / "make_golden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


MAKER = _load_maker()
GOLDEN_MPC = json.loads((DATA / "golden_mpc.json").read_text())
EPISODES, GOLDEN_EDMD = MAKER.read_edmd(DATA / "golden_edmd.npz")


def test_study_trials_csv_is_byte_identical(tmp_path):
    spec = json.loads((DATA / "golden_study.json").read_text())
    got = MAKER.study_csv(tmp_path, spec)
    want = (DATA / "golden_study_trials.csv").read_bytes()
    if got != want:
        got_lines, want_lines = got.decode().splitlines(), want.decode().splitlines()
        diff = next((i for i, (a, b) in enumerate(zip(got_lines, want_lines)) if a != b),
                    min(len(got_lines), len(want_lines)))
        pytest.fail(f"trials.csv differs from the golden file at line {diff + 1}:\n"
                    f"  got:    {got_lines[diff] if diff < len(got_lines) else '<end>'}\n"
                    f"  golden: {want_lines[diff] if diff < len(want_lines) else '<end>'}")


@pytest.mark.parametrize("spec", list(GOLDEN_EDMD))
def test_edmd_fit_matches_golden(spec):
    got = MAKER.edmd_models(EPISODES, [spec])[spec]
    for name, g, w in zip("ABc", got, GOLDEN_EDMD[spec]):
        assert g.shape == w.shape, name
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-12, err_msg=f"{spec}: {name}")


def test_the_golden_files_cover_something():
    assert len(GOLDEN_EDMD) >= 2 and len(EPISODES) >= 2
    for entry in GOLDEN_MPC["problems"].values():
        ref = np.array(entry["reference_u_plan"])
        assert ref.shape == (GOLDEN_MPC["horizon"], 2)
        assert (np.abs(ref) > 1 - 1e-7).any(), "the input box should bind in the reference"
        assert entry["backends"]


MPC_CASES = [pytest.param(problem, name, id=f"{problem}-{name}")
             for problem in GOLDEN_MPC["problems"] for name in solvers.available()]


@pytest.mark.parametrize("problem, name", MPC_CASES)
def test_mpc_plan_matches_golden(problem, name):
    entry = GOLDEN_MPC["problems"][problem]
    ref = np.array(entry["reference_u_plan"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u, plan, status, _ = MAKER.mpc_plan(MAKER.mpc_problems()[problem], name)
    assert status in ("solved", "solved_inaccurate"), status
    assert plan is not None and plan.shape == ref.shape
    stored = entry["backends"].get(name)
    if stored is None:  # a back end added since the file was made
        np.testing.assert_allclose(plan, ref, rtol=0, atol=NEW_BACKEND_TOL)
        np.testing.assert_allclose(u, ref[0], rtol=0, atol=NEW_BACKEND_TOL)
        return
    tol = max(4 * stored["error"], 1e-9)
    np.testing.assert_allclose(u, stored["u"], rtol=0, atol=tol, err_msg="first input")
    np.testing.assert_allclose(plan, stored["u_plan"], rtol=0, atol=tol, err_msg="u_plan")
    np.testing.assert_allclose(plan, ref, rtol=0, atol=tol, err_msg="against the reference")
