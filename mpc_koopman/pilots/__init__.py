"""Synthetic participants: a base pilot corrupted by human-like traits.

A :class:`Pilot` wraps a base policy ``policy(x) -> u`` (passed in; this module knows no
scenario) and degrades it step by step, each trait a field of :class:`Traits`. The base
policy is a *family*'s (:mod:`~mpc_koopman.pilots.families`): the scenario's heuristic pilot
(the default), a crossover-model pilot (:mod:`~mpc_koopman.pilots.crossover`) or a pilot
cloned from demonstrations (:mod:`~mpc_koopman.pilots.cloned`); the traits act the same on
every family:

1. **reaction delay** -- the pilot acts on the state seen ``delay`` steps ago, and holds the
   stick at rest (u = 0) until it has seen that many;
2. **gain** -- the intended input is scaled (< 1 under-corrects, as novices do; > 1 over-);
3. **bursts of wrong-direction input** -- a burst starts with probability ``burst_rate`` per
   step, lasts a geometric number of steps of mean ``burst_length``, and flips the sign of one
   input (chosen at the burst's start);
4. **remnant** -- white Gaussian noise of standard deviation ``noise`` on every input;
5. **sticky lag** -- with probability ``sticky`` the previous output is repeated unchanged
   (the "laggy" pilot of the shared-autonomy literature);
6. **joystick dead zone** (|u_i| < ``dead_zone`` -> 0, no rescaling) and **saturation**
   (clip to +-``saturation``, the range the participant actually deflects the stick);
7. **corruption** -- with probability ``corrupt`` per step and input, the input is replaced
   by a uniform random value in [-saturation, saturation] (the literature's "noisy" pilot).

**Populations.** :func:`make_population` draws the participants of a study from a
population's trait ranges, read from a TOML file (:mod:`~mpc_koopman.pilots.spec`): the
package holds ``calibrated`` (the default, calibrated to the paper's user-alone evidence),
one population per deficit family (``delay``, ``remnant``, ``lag``, ``bursts``,
``low-gain``) and the literature's ``laggy`` and ``noisy`` pilots
(:func:`population_names`).

**Learning with practice.** Before trial n the pilot's noise, sticky and burst
probabilities, and gain error (``gain - 1``) are the initial values times
``r(n) = plateau + (1 - plateau) exp(-n / learning_trials)``: an exponential skill curve from
the untrained traits (n = 0) toward a fraction ``plateau`` of them (``plateau = 1``: no
learning). Delay, dead zone and saturation do not learn: they are physiology and hardware.

**Pacing.** Delays are in environment steps. The population generator assumes the paper's
pacing: 0.02 s steps shown at 0.2x real time (10 steps per wall-clock second), so a human
reaction time of 0.2-0.4 s is 2-4 steps (:func:`delay_steps`; pass ``dt`` and ``speed`` to
:func:`make_population` for another pacing).


All randomness comes from the ``numpy.random.Generator`` given to :meth:`Pilot.start_trial`;
the same generator state and states give the same inputs. The base policy must be a pure
function of the state (it is called once more per trial, to learn the input size), or have
memory held per trial by its ``runner(capacity)`` (a :class:`~mpc_koopman.pilots.squad.
PolicyRunner`, which draws its own randomness from a child of the trial's generator); and,
for a picklable pilot, be picklable itself (a module-level function or a picklable object).

The calibration of the population to the paper's user-alone evidence, and what it achieves
alone, are in ``docs/pilots.md`` with the commands that regenerate them.

Modules: :mod:`~mpc_koopman.pilots.traits` (the traits, the pacing),
:mod:`~mpc_koopman.pilots.squad` (:class:`Pilot`, and :class:`Squad`, many pilots in one
vectorised call), :mod:`~mpc_koopman.pilots.spec` (populations as data),
:mod:`~mpc_koopman.pilots.population` (:func:`make_population`),
:mod:`~mpc_koopman.pilots.families` (the base pilots, registered by name).
"""

from mpc_koopman.pilots import families
from mpc_koopman.pilots.cloned import ClonedPilot
from mpc_koopman.pilots.crossover import CrossoverPilot, Loop
from mpc_koopman.pilots.families import PilotFamily
from mpc_koopman.pilots.population import (
    DEAD_ZONE,
    GROUPS,
    Participant,
    Population,
    fix_traits,
    make_population,
)
from mpc_koopman.pilots.spec import (
    JITTER,
    RANGE_KEYS,
    PopulationSpec,
    population_names,
    population_spec,
)
from mpc_koopman.pilots.squad import Pilot, PolicyRunner, Squad
from mpc_koopman.pilots.traits import PAPER_DT, PAPER_SPEED, Traits, delay_steps

__all__ = [
    "Traits",
    "Pilot",
    "Squad",
    "PolicyRunner",
    "PilotFamily",
    "families",
    "CrossoverPilot",
    "Loop",
    "ClonedPilot",
    "Participant",
    "Population",
    "make_population",
    "fix_traits",
    "PopulationSpec",
    "population_spec",
    "population_names",
    "RANGE_KEYS",
    "JITTER",
    "GROUPS",
    "DEAD_ZONE",
    "delay_steps",
    "PAPER_DT",
    "PAPER_SPEED",
]
