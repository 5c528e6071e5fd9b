"""Per-trial measures on hand-made trajectories, with hand-computed reference values."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.special import erf

from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.study.measures import (
    Ergodicity,
    TrialMeasures,
    actuated,
    agreement,
    ergodicity,
    heatmap,
    measure_trial,
    model_similarity,
    path_length,
    running_cost,
)

BOX = np.array([[-10.0, 10.0], [0.0, 15.0]])
GOAL = np.array([0.0, 5.0])

finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


# ---------------------------------------------------------------- path length
def test_path_length_of_known_polyline():
    # 3-4-5 triangle legs then back along the hypotenuse: 3 + 4 + 5
    P = [[0, 0], [3, 0], [3, 4], [0, 0]]
    assert path_length(P) == pytest.approx(12.0)


def test_path_length_short_inputs_and_shape_check():
    assert path_length(np.zeros((1, 2))) == 0.0
    assert path_length(np.zeros((0, 2))) == 0.0
    with pytest.raises(DimensionError, match="P must be 2-dimensional"):
        path_length([1.0, 2.0])


@given(arrays(float, st.tuples(st.integers(2, 30), st.just(2)), elements=finite))
def test_path_length_at_least_straight_line(P):
    assert path_length(P) >= np.linalg.norm(P[-1] - P[0]) - 1e-9


# ---------------------------------------------------------------- agreement
def test_agreement_of_known_inputs():
    U_user = [[0.5, -0.2], [0.3, 0.4], [-0.1, 0.0]]
    U_opt = [[0.9, -0.7], [-0.2, 0.1], [-0.5, 0.3]]
    # agree: (0,0) (0,1) (1,1) (2,0); disagree: (1,0) (2,1) -- a 0 against 0.3
    assert agreement(U_user, U_opt) == pytest.approx(4 / 6)


def test_agreement_through_dead_zones():
    # input 0: one-sided zone (u <= 0.1 is off, like a main engine); input 1: |u| <= 0.05 off
    low, high = [-np.inf, -0.05], [0.1, 0.05]
    U_user = [[-0.8, 0.02], [0.05, 0.3], [0.5, -0.04]]
    U_opt = [[0.08, -0.03], [0.6, -0.2], [0.2, 0.01]]
    # raw signs agree at (1, 0) and (2, 0) only
    assert agreement(U_user, U_opt) == pytest.approx(2 / 6)
    # actuated: user [[0,0],[0,.3],[.5,0]], opt [[0,0],[.6,-.2],[.2,0]] -> 4 of 6 agree
    assert agreement(U_user, U_opt, low, high) == pytest.approx(4 / 6)
    np.testing.assert_array_equal(actuated(U_user, low, high), [[0, 0], [0, 0.3], [0.5, 0]])


def test_agreement_edge_cases():
    assert math.isnan(agreement(np.zeros((0, 2)), np.zeros((0, 2))))
    with pytest.raises(DimensionError, match=r"U_opt must have shape \(3, 2\)"):
        agreement(np.zeros((3, 2)), np.zeros((3, 1)))
    with pytest.raises(ArgumentError, match="together"):
        agreement(np.zeros((3, 2)), np.zeros((3, 2)), dead_low=[0, 0])
    with pytest.raises(ArgumentError, match="dead_high must not contain NaN"):
        agreement(np.zeros((3, 2)), np.zeros((3, 2)), [0, 0], [np.nan, 0])


@given(
    arrays(float, (12, 2), elements=st.floats(-1, 1)),
    arrays(float, (12, 2), elements=st.floats(-1, 1)),
)
def test_agreement_is_a_symmetric_fraction(A, B):
    a = agreement(A, B)
    assert 0.0 <= a <= 1.0
    assert a == agreement(B, A)
    assert agreement(A, A) == 1.0
    assert 0.0 <= agreement(A, B, [-0.05, -np.inf], [0.05, 0.0]) <= 1.0


# ---------------------------------------------------------------- cost
def test_running_cost_hand_computed():
    X = [[1.0, 2.0], [0.0, 1.0], [0.0, 0.0]]
    U = [[1.0], [-2.0]]
    Q = [[2.0, 0.0], [0.0, 1.0]]
    R = [[3.0]]
    # states vs x_ref = (0, 1): e = (1,1), (0,0), (0,-1) -> 2+1, 0, 1 = 4
    # inputs vs u_ref = 0.5: v = 0.5, -2.5 -> 3 * (0.25 + 6.25) = 19.5
    assert running_cost(X, U, [0, 1], [0.5], Q, R) == pytest.approx(23.5)
    # identity weights and zero input reference by default: 2 + 0 + 1 + 1 + 4
    assert running_cost(X, U, [0, 1]) == pytest.approx(8.0)


def test_running_cost_shape_errors():
    with pytest.raises(DimensionError, match=r"Q must have shape \(2, 2\)"):
        running_cost(np.zeros((3, 2)), np.zeros((2, 1)), [0, 0], Q=np.eye(3))
    with pytest.raises(DimensionError, match=r"x_ref must have shape \(2,\)"):
        running_cost(np.zeros((3, 2)), np.zeros((2, 1)), [0, 0, 0])


# ---------------------------------------------------------------- ergodicity
@pytest.fixture(scope="module")
def erg():
    return Ergodicity(BOX, GOAL, sigma=1.0, n_coeffs=10)


def test_target_coefficients_match_closed_form_inside_the_box(erg):
    # The goal is > 5 sigma from every edge, so the truncated Gaussian is the free one to
    # ~1e-7 and its cosine moments are cos(w mu) exp(-(w sigma)^2 / 2) per axis.
    k = np.arange(10)
    mom = []
    for i in range(2):
        w = np.pi * k / (BOX[i, 1] - BOX[i, 0])
        mom.append(np.cos(w * (GOAL[i] - BOX[i, 0])) * np.exp(-0.5 * w**2))
    h = np.sqrt(20 * 15 * np.outer(np.where(k == 0, 1, 0.5), np.where(k == 0, 1, 0.5)))
    np.testing.assert_allclose(erg.phi, np.outer(*mom) / h, atol=1e-6)
    assert erg.h[0, 0] == pytest.approx(math.sqrt(300))
    assert erg.lam[3, 4] == pytest.approx(26**-1.5)


def test_target_renormalised_when_truncated():
    # Goal on the floor: half the Gaussian is cut off in y. Mean of the half-normal on
    # [0, L] for k = 1: integral of cos(pi y / L) over the half-normal density, by quadrature
    # on a fine grid here, independent of the module's Gauss-Legendre rule.
    box = [[-10, 10], [0, 15]]
    e = Ergodicity(box, [0, 0], sigma=2.0, n_coeffs=3)
    y = np.linspace(0, 15, 300001)
    p = np.exp(-0.5 * (y / 2.0) ** 2)
    mass = np.trapezoid(p, y)
    assert mass == pytest.approx(2.0 * math.sqrt(2 * math.pi) / 2 * erf(15 / (2 * math.sqrt(2))))
    m1 = np.trapezoid(p * np.cos(np.pi * y / 15), y) / mass
    assert e.phi[0, 1] * e.h[0, 1] == pytest.approx(m1, rel=1e-8)
    assert e.phi[0, 0] * e.h[0, 0] == pytest.approx(1.0)


def test_metric_zero_for_own_distribution_and_small_for_an_iid_sample(erg):
    rng = np.random.default_rng(0)
    S = rng.normal(GOAL, 1.0, size=(20000, 2))
    uniform = rng.uniform(BOX[:, 0], BOX[:, 1], size=(20000, 2))
    m_gauss, m_unif = erg.metric(S), erg.metric(uniform)
    assert m_gauss < 1e-5
    assert m_unif > 100 * m_gauss


def test_near_goal_more_ergodic_than_far(erg):
    rng = np.random.default_rng(1)
    near = GOAL + rng.normal(0, 0.5, size=(500, 2))
    far = np.array([8.0, 13.0]) + rng.normal(0, 0.5, size=(500, 2))
    # an approach from the start to the goal that then hovers there
    start = np.array([-6.0, 12.0])
    approach = np.vstack([np.linspace(start, GOAL, 100), np.repeat([GOAL], 400, axis=0)])
    assert erg.metric(near) < erg.metric(approach) < erg.metric(far)


def test_points_outside_the_box_are_clipped(erg):
    assert erg.metric([[30.0, -5.0]]) == pytest.approx(erg.metric([[10.0, 0.0]]))


def test_functional_form_and_errors(erg):
    P = np.array([[0.0, 5.0], [1.0, 6.0]])
    assert ergodicity(P, BOX, GOAL) == pytest.approx(erg.metric(P))
    with pytest.raises(ArgumentError, match="inside box"):
        Ergodicity(BOX, [11, 5])
    with pytest.raises(ArgumentError, match="lo < hi"):
        Ergodicity([[1, 0], [0, 1]], [0.5, 0.5])
    with pytest.raises(ArgumentError, match="sigma must be > 0"):
        Ergodicity(BOX, GOAL, sigma=0.0)
    with pytest.raises(ArgumentError, match="at least one position"):
        erg.metric(np.zeros((0, 2)))
    with pytest.raises(DimensionError, match=r"P must have shape \(n, 2\)"):
        erg.metric(np.zeros((4, 3)))


@settings(max_examples=50, deadline=None)
@given(arrays(float, st.tuples(st.integers(1, 40), st.just(2)), elements=finite))
def test_metric_nonnegative(P):
    assert ergodicity(P, BOX, GOAL) >= 0.0


# ---------------------------------------------------------------- heat map
def test_heatmap_counts_time_and_adds_across_trials():
    box = [[0, 4], [0, 2]]
    A = np.array([[0.5, 0.5], [0.5, 0.5], [3.5, 1.5]])
    B = np.array([[3.9, 1.9], [9.0, -1.0]])  # the second is outside: clipped into (3, 0)
    HA, xe, ye = heatmap(A, box, bins=(4, 2), dt=0.02)
    HB, _, _ = heatmap(B, box, bins=(4, 2), dt=0.02)
    expect_a = np.zeros((4, 2))
    expect_a[0, 0], expect_a[3, 1] = 0.04, 0.02
    np.testing.assert_allclose(HA, expect_a)
    np.testing.assert_allclose(xe, [0, 1, 2, 3, 4])
    assert HB[3, 1] == pytest.approx(0.02) and HB[3, 0] == pytest.approx(0.02)
    H, _, _ = heatmap(np.vstack([A, B]), box, bins=(4, 2), dt=0.02)
    np.testing.assert_allclose(H, HA + HB)
    assert H.sum() == pytest.approx(5 * 0.02)
    with pytest.raises(ArgumentError, match="bins"):
        heatmap(A, box, bins=0)


# ---------------------------------------------------------------- trial
def _task():
    return SimpleNamespace(
        x_goal=np.array([0.0, 5.0, 0.0]),
        Q=np.eye(3),
        R=np.eye(2),
        u_min=-np.ones(2),
        u_max=np.ones(2),
        dead_low=np.array([-np.inf, -0.05]),
        dead_high=np.array([0.0, 0.05]),
        dt=0.02,
        plane=(0, 1),
        box=BOX,
        success=lambda x: bool(np.hypot(x[0], x[1] - 5.0) < 1.0),
    )


def test_measure_trial_combines_the_measures():
    task = _task()
    X = np.array([[3.0, 9.0, 0.1], [0.0, 9.0, 0.0], [0.0, 5.0, 0.0]])
    U_user = np.array([[0.5, -0.5], [-0.2, 0.01]])
    U_opt = np.array([[0.4, 0.3], [0.3, -0.02]])
    U_app = np.array([[0.5, 0.0], [0.0, 0.0]])
    m = measure_trial(X, U_user, U_opt, U_app, task)
    assert isinstance(m, TrialMeasures)
    assert m.success and m.steps == 2 and m.time_s == pytest.approx(0.04)
    assert m.path_length == pytest.approx(3 + 4)
    assert m.cost == pytest.approx(running_cost(X, U_app, task.x_goal))
    assert m.agreement == pytest.approx(1 / 4)
    # actuated: user [[.5,-.5],[0,0]] vs opt [[.4,.3],[.3,0]] -> (0,0) and (1,1) agree
    assert m.agreement_actuated == pytest.approx(2 / 4)
    assert m.ergodicity == pytest.approx(Ergodicity(BOX, [0, 5]).metric(X[:, :2]))
    d = m.to_dict()
    assert set(d) == {
        "success",
        "steps",
        "time_s",
        "path_length",
        "cost",
        "agreement",
        "agreement_actuated",
        "ergodicity",
    }
    m2 = measure_trial(X, U_user, None, U_app, task, success=False)
    assert not m2.success and math.isnan(m2.agreement)


def test_steps_without_u_opt_are_left_out_of_agreement():
    task = _task()
    X = np.array([[3.0, 9.0, 0.1], [0.0, 9.0, 0.0], [0.0, 5.0, 0.0]])
    U_user = np.array([[0.5, -0.5], [-0.2, 0.01]])
    U_opt = np.array([[0.4, 0.3], [np.nan, np.nan]])  # the controller fell back at step 1
    m = measure_trial(X, U_user, U_opt, U_user, task)
    assert m.agreement == pytest.approx(1 / 2)  # step 0 only: (0.5, 0.4) agree, (-.5, .3) not


def test_measure_trial_shape_errors():
    task = _task()
    with pytest.raises(DimensionError, match=r"U_user must have shape \(2, 2\)"):
        measure_trial(np.zeros((3, 3)), np.zeros((3, 2)), None, np.zeros((2, 2)), task)


# ---------------------------------------------------------------- model similarity
def test_model_similarity_hand_computed():
    A1 = np.array([[1.0, 0.02], [0.0, 1.0]])
    A2 = np.array([[1.1, 0.02], [0.0, 0.9]])
    B1 = np.array([[0.0], [2.0]])
    B2 = np.array([[0.0], [2.2]])
    models = [SimpleNamespace(A=A1, B=B1), SimpleNamespace(A=A2, B=B2)]
    sim = model_similarity(models)
    s = math.sqrt(0.005)  # sample std of (1, 1.1) and of (1, 0.9)
    # A: entries with |mean| >= 1% of 1.05 are (0,0), (0,1), (1,1): cv = s/1.05, 0, s/0.95
    assert sim["A"]["n_entries"] == 3
    assert sim["A"]["pct"] == pytest.approx(100 * (s / 1.05 + s / 0.95) / 3)
    assert sim["A"]["norm_pct"] == pytest.approx(
        100 * math.sqrt(2 * 0.005) / math.sqrt(1.05**2 + 0.02**2 + 0.95**2)
    )
    # B: the zero entry is left out; (2, 2.2) -> std 0.1414, mean 2.1
    assert sim["B"]["n_entries"] == 1
    assert sim["B"]["pct"] == pytest.approx(100 * math.sqrt(0.02) / 2.1)
    assert sim["n_models"] == 2


def test_model_similarity_errors():
    m = SimpleNamespace(A=np.eye(2), B=np.ones((2, 1)))
    with pytest.raises(ArgumentError, match="at least 2 models"):
        model_similarity([m])
    with pytest.raises(DimensionError, match="every model's A"):
        model_similarity([m, SimpleNamespace(A=np.eye(3), B=np.ones((3, 1)))])
