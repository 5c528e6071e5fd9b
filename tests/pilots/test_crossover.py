"""The crossover-model pilot on a linear plant: the closed loop's crossover frequency and phase
margin, identified from a simulated response to sines injected at the plant's input, match the
model's formula (:func:`mpc_koopman.pilots.crossover.loop_margins`)."""

import math

import numpy as np
import pytest

from mpc_koopman.core.errors import ArgumentError
from mpc_koopman.pilots import Squad, Traits
from mpc_koopman.pilots.crossover import CrossoverPilot, Loop, adapted_crossover, loop_margins

DT = 0.002  # s: a fine step, so the sample and hold is a small part of the delay
SETTLE, WINDOW = 2000, 10000  # steps before the measured window, and the window (20 s)


def identify(pilot, delay, omegas):
    """|L| and arg L at each frequency: a double integrator ``p'' = Kc u`` flown by
    ``pilot`` with ``u = u_pilot + sin(w t)``; the loop transfer at the plant's input is
    ``L = -U_pilot / U`` (the classic measurement of a human operator in the loop)."""
    kc = pilot.loops[0].plant_gain
    k = len(omegas)
    squad = Squad(pilot, capacity=k)
    for slot in range(k):
        squad.start(slot, Traits(delay=delay, saturation=100.0), np.random.default_rng(slot))
    x = np.zeros((k, 2))
    t = np.arange(SETTLE + WINDOW) * DT
    d = np.sin(np.outer(t, omegas))  # (T, k)
    up, u = np.zeros((WINDOW, k)), np.zeros((WINDOW, k))
    for step in range(SETTLE + WINDOW):
        u_pilot = squad.act(x)[:, 0]
        u_in = u_pilot + d[step]
        if step >= SETTLE:
            up[step - SETTLE], u[step - SETTLE] = u_pilot, u_in
        # the exact step of the double integrator under a held input
        x = np.stack([x[:, 0] + DT * x[:, 1] + 0.5 * DT * DT * kc * u_in,
                      x[:, 1] + DT * kc * u_in], axis=1)
    phasor = np.exp(-1j * np.outer(t[SETTLE:], omegas))
    L = -(up * phasor).sum(axis=0) / (u * phasor).sum(axis=0)
    return np.abs(L), np.angle(L)


def crossover_of(omegas, gain, phase):
    """The frequency where |L| = 1 (log-log interpolation) and the phase margin there."""
    lg = np.log(gain)
    i = int(np.flatnonzero((lg[:-1] >= 0) & (lg[1:] < 0))[0])
    f = lg[i] / (lg[i] - lg[i + 1])
    lw = np.log(omegas[i]) + f * (np.log(omegas[i + 1]) - np.log(omegas[i]))
    ph = np.unwrap(phase)
    pm = 180.0 + math.degrees(ph[i] + f * (ph[i + 1] - ph[i]))
    return math.exp(lw), pm


def omegas_around(wc):
    """Frequencies with a whole number of periods in the window, bracketing ``wc``."""
    n0 = wc * WINDOW * DT / (2 * math.pi)
    return 2 * math.pi * np.arange(max(1, int(n0) - 3), int(n0) + 5) / (WINDOW * DT)


@pytest.mark.parametrize("kc, wc, lead, lag, delay", [
    (2.0, 3.0, 3.0, 0.05, 50),      # a 0.1 s delay and a 0.05 s neuromuscular lag
    (-0.5, 4.0, 2.0, 0.0, 100),     # a negative plant gain, no lag, a 0.2 s delay
])
def test_identified_crossover_and_margin_match_the_formula(kc, wc, lead, lag, delay):
    loop = Loop(position=0, rate=1, plant_gain=kc, wc=wc, lead=lead, output=0)
    pilot = CrossoverPilot([loop], nu=1, dt=DT, lag=lag)
    omegas = omegas_around(wc)
    w_id, pm_id = crossover_of(omegas, *identify(pilot, delay, omegas))
    model = loop_margins(loop, (delay + 0.5) * DT, lag)
    assert w_id == pytest.approx(model["wc"], rel=0.005)
    assert pm_id == pytest.approx(model["phase_margin"], abs=0.5)
    # the crossover model proper, 90 deg - wc tau_e, short by the lead's atan(1 / lead)
    assert model["crossover_model"] - pm_id == pytest.approx(
        math.degrees(math.atan(1 / lead)), abs=1.5)


def test_a_longer_delay_lowers_the_crossover_to_keep_the_margin():
    loop = Loop(position=0, rate=1, plant_gain=1.0, wc=6.0, lead=3.0, output=0)
    pilot = CrossoverPilot([loop], nu=1, dt=DT, min_margin=40.0)
    delay = 150  # 0.3 s: at wc = 6 the margin would be negative
    w_adapted = pilot.crossovers(delay)[0]
    assert w_adapted < 6.0
    assert adapted_crossover(loop, (delay + 0.5) * DT, 0.0, 40.0) == w_adapted
    omegas = omegas_around(w_adapted)
    w_id, pm_id = crossover_of(omegas, *identify(pilot, delay, omegas))
    assert w_id == pytest.approx(w_adapted, rel=0.005)
    assert pm_id == pytest.approx(40.0, abs=0.5)
    assert pilot.crossovers(0)[0] == 6.0  # without a delay it keeps its preference


def test_remnant_scales_with_the_signal():
    loop = Loop(position=0, rate=1, plant_gain=1.0, wc=2.0, lead=3.0, output=0)
    pilot = CrossoverPilot([loop], nu=1, dt=0.02, remnant=0.3, rms_time=0.5)
    out = {}
    for scale in (1.0, 10.0):
        runner = pilot.runner(1)
        runner.start(0, np.random.default_rng(5), Traits())
        flown = [runner(np.array([[scale, 0.0]]))[0, 0] for _ in range(3000)]
        out[scale] = np.array(flown[500:]) - pilot(np.array([scale, 0.0]))[0]
    assert np.std(out[1.0]) > 0.0
    np.testing.assert_allclose(out[10.0], 10.0 * out[1.0], rtol=1e-9, atol=1e-12)
    assert np.std(out[1.0]) / abs(pilot(np.array([1.0, 0.0]))[0]) == pytest.approx(0.3, rel=0.25)


def test_bad_loops_are_refused():
    with pytest.raises(ArgumentError, match="plant_gain"):
        Loop(position=0, rate=1, plant_gain=0.0, wc=1.0, lead=1.0)
    with pytest.raises(ArgumentError, match="wc"):
        Loop(position=0, rate=1, plant_gain=1.0, wc=0.0, lead=1.0)
    loop = Loop(position=0, rate=1, plant_gain=1.0, wc=1.0, lead=1.0, output=0)
    with pytest.raises(ArgumentError, match="exactly one loop"):
        CrossoverPilot([loop], nu=2, dt=0.02)
    outer = Loop(position=0, rate=1, plant_gain=1.0, wc=1.0, lead=1.0, feeds=0)
    with pytest.raises(ArgumentError, match="before the inner loop"):
        CrossoverPilot([loop, outer], nu=1, dt=0.02)


def test_an_outer_loop_keeps_its_fraction_of_the_inner_crossover():
    outer = Loop(position=0, rate=1, plant_gain=-2.0, wc=1.5, lead=3.0, feeds=1)
    inner = Loop(position=2, rate=3, plant_gain=1.0, wc=5.0, lead=3.0, output=0)
    pilot = CrossoverPilot([outer, inner], nu=1, dt=0.02, lag=0.02, min_margin=30.0)
    np.testing.assert_array_equal(pilot.crossovers(0), [1.5, 5.0])
    w_outer, w_inner = pilot.crossovers(10)
    assert w_inner < 5.0 and w_outer / w_inner == pytest.approx(0.3)
