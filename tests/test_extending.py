"""docs/extending.md runs as written, and what it registers passes the common checks.

The page's python blocks that start with ``# <module>.py`` are saved as modules in a
temporary directory and imported there (as a user's own modules: importable, so their
classes pickle); the other blocks run as a script after them. Each test starts from the
registries as they were and restores them afterwards (the gates', the formulations', the
scenarios', the controller kinds'), and forgets the modules, so nothing leaks into the
tests that run after it on the same worker.

The checks are those of the built-in registrations, called on one case: the gate battery of
tests/test_common.py (raw and with the lander's dead zones), the scenario battery there, and
the controller tests of tests/control/test_protocol.py on the formulation (in the MPC and
the lifted MPC) and on the controller kind.
"""

import importlib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import scenarios
from mpc_koopman.control.factory import CONTROLLERS
from mpc_koopman.control.mpc import FORMULATIONS, formulation_names
from mpc_koopman.control.protocol import AffineController
from mpc_koopman.shared import gates
from tests import test_common as common
from tests.control import test_protocol as protocol

PAGE = Path(__file__).resolve().parents[1] / "docs" / "extending.md"
BLOCKS = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
MODULES = {m.group(1): b for b in BLOCKS if (m := re.match(r"# (\w+)\.py\n", b))}
SCRIPTS = [b for b in BLOCKS if not re.match(r"# \w+\.py\n", b)]

# What the page registers, by registry.
GATE, FORM, SCENARIO, KIND = "nudge", "unshortcut", "point_mass", "gentle-mpc"


def _nudge_promise(gate, uu, uo, agree):
    """The nudge gate's rule, from the page's words: the user's value where the effective
    signs agree, else gain times u*."""
    return np.where(agree, uu, gate.gain * uo)


@pytest.fixture
def extended(tmp_path, monkeypatch):
    """The page's modules imported from ``tmp_path`` (registering what they define), with
    every registry and ``sys.modules`` restored at teardown."""
    registries = (gates.REGISTRY._factories, FORMULATIONS, scenarios.REGISTRY,
                  CONTROLLERS._factories)
    saved = [dict(r) for r in registries]
    for name, code in MODULES.items():
        (tmp_path / f"{name}.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        yield {name: importlib.import_module(name) for name in MODULES}
    finally:
        for registry, before in zip(registries, saved, strict=True):
            registry.clear()
            registry.update(before)
        for name in MODULES:
            sys.modules.pop(name, None)


def test_the_page_has_each_example():
    assert set(MODULES) == {"my_gates", "my_forms", "my_point_mass", "my_kinds"}
    assert SCRIPTS, "the page shows how the registrations are used"


def test_the_page_runs_as_written(extended, capsys):
    for i, code in enumerate(SCRIPTS):
        exec(compile(code, f"docs/extending.md (script {i})", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[:2] for line in out] == [["mpc:form=unshortcut", "success"],
                                                  ["gentle-mpc", "success"]]


def test_registrations_are_the_toolkits_names(extended):
    assert GATE in gates.names(needs_state=False)
    assert FORM in formulation_names("linear")
    assert SCENARIO in scenarios.names()
    assert KIND in CONTROLLERS.names()


def test_nothing_is_left_registered():
    """Outside the fixture nothing of the page is registered (after the tests above on this
    worker, this shows that the fixture restored the registries)."""
    assert GATE not in gates.names()
    assert FORM not in FORMULATIONS
    assert SCENARIO not in scenarios.names()
    assert KIND not in CONTROLLERS.names()


@pytest.mark.parametrize("variant", common.GATE_VARIANTS)
@pytest.mark.parametrize("check", common.GATE_CHECKS, ids=lambda f: f.__name__)
def test_gate_passes_the_common_checks(extended, monkeypatch, variant, check):
    monkeypatch.setitem(common.PROMISES, extended["my_gates"].Nudge, _nudge_promise)
    case = f"{GATE}@{variant}"
    check(case, common.make_gate(case))


def test_gate_explains_what_it_did(extended):
    gate = gates.get("nudge:gain=0.3")
    u, decision = gate.decide(np.array([[0.5, -0.2]]), np.array([[0.4, 0.6]]))
    np.testing.assert_array_equal(u, [[0.5, 0.3 * 0.6]])
    np.testing.assert_array_equal(decision, [["passed", "changed"]])
    for spec, word in (("nudge:gain=0", "blocked"), ("nudge:gain=1", "replaced")):
        assert gates.get(spec).decide(np.array([[-0.2]]), np.array([[0.6]]))[1][0, 0] == word


@pytest.mark.parametrize("check", common.SCENARIO_CHECKS, ids=lambda f: f.__name__)
def test_scenario_passes_the_common_checks(extended, check):
    check(SCENARIO, scenarios.get(SCENARIO))


def test_scenario_renders(extended):
    env = scenarios.get(SCENARIO).make_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (100, 400, 3) and frame.dtype == np.uint8
    env.close()


# The controller tests of tests/control/test_protocol.py, each on one (spec, controller).
PROTOCOL_CHECKS = [
    protocol.test_follows_the_protocol,
    protocol.test_input_is_finite_and_in_the_box,
    protocol.test_status_after_a_failure,
    protocol.test_reset_makes_a_fresh_controller,
    protocol.test_spawned_copies_are_independent,
    protocol.test_batch_equals_the_loop,
]
CONTROLLER_SPECS = [f"mpc:form={FORM}", f"lifted-mpc:form={FORM}", KIND]


@pytest.mark.parametrize("spec", CONTROLLER_SPECS)
def test_controller_passes_the_protocol_checks(extended, monkeypatch, spec):
    monkeypatch.setitem(protocol.MODELS, KIND, protocol.MODELS["mpc"])
    ctrl = protocol.build(spec)
    assert ctrl.form == (FORM if "form=" in spec else "condensed")
    for check in PROTOCOL_CHECKS:
        check((spec, ctrl))
    for bad in (np.nan, np.inf, -np.inf):
        protocol.test_non_finite_state_is_refused((spec, ctrl), bad)
    if isinstance(ctrl, AffineController):
        protocol.test_affine_law_equals_control(spec)
