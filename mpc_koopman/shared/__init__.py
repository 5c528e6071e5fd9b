"""Shared control: gates that arbitrate the user's input against u*, the state gates (the
safety filter), and :class:`SharedController`, the step that joins a controller and a gate.

- :mod:`.gates`: the rules on arrays (half-plane, magnitude, replace, blend, user-only,
  autonomy) and their registry (``gates.get("magnitude:delta=0.3")``);
- :mod:`.safety`: the state gates (``safety-filter``, ``sampled-filter``), registered in the
  same registry;
- :mod:`.controller`: :class:`SharedController` and its two halves, ``propose`` and
  ``arbitrate``, which the rollout engine applies to many trials at once.
"""

from mpc_koopman.shared import gates, safety  # noqa: F401  (safety registers the state gates)
from mpc_koopman.shared.controller import SharedController

__all__ = ["gates", "safety", "SharedController"]
