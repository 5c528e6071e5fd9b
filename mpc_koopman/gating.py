"""Gates: how the user's input and the optimal input u* combine into the applied input.

Each gate is a callable ``gate(u_user, u_opt) -> u_applied`` on arrays of shape (nu,).

=================  =============================================================  ==========
name               rule, per input dimension                                      source
=================  =============================================================  ==========
``half-plane``     the user's value if it has the sign of u*, else 0              the paper
``magnitude``      the user's value projected into the box u* +- delta            variant
``replace``        the user's value if it has the sign of u*, else u*             variant
``blend``          alpha u* + (1 - alpha) u_user                                  variant
``user-only``      the user's value (no assistance; the User Control paradigm)    baseline
``autonomy``       u* (the user is ignored)                                       baseline
=================  =============================================================  ==========

Actuator-aware comparison
-------------------------
The sign rules (``half-plane``, ``replace``) and :meth:`Gate.agreement` can compare what the
actuators will *do* rather than the raw numbers: give ``dead_low``/``dead_high`` (nu,), the
interval of each input in which its actuator does nothing (the lander's main engine:
``(-inf, 0]``; its side engines ``[-0.5, 0.5]``). A value in the dead zone counts as 0, so a
user who leaves the main engine off agrees with a u* that asks for ``-0.3`` (also off), and a
side command of 0.8 disagrees with a u* of 0.3 (which fires nothing). Without dead zones the
raw signs are compared, exactly as the paper did.
"""

import numpy as np

from ._validation import as_vector, check_scalar
from .registry import Registry

__all__ = [
    "Gate", "HalfPlane", "Magnitude", "Replace", "Blend", "UserOnly", "Autonomy",
    "get", "names", "REGISTRY",
]

REGISTRY = Registry("gate")


class Gate:
    """Base class of the gates.

    Parameters
    ----------
    dead_low, dead_high : array_like, (nu,), optional
        Per input, the closed interval in which the actuator is off. Both or neither.
    """

    name = ""

    def __init__(self, dead_low=None, dead_high=None):
        if (dead_low is None) != (dead_high is None):
            raise ValueError("give both dead_low and dead_high, or neither")
        if dead_low is not None:
            dead_low = as_vector(dead_low, "dead_low", finite=False)
            dead_high = as_vector(dead_high, "dead_high", len(dead_low), finite=False)
            if np.any(dead_low > dead_high):
                raise ValueError(f"dead_low must be <= dead_high, got {dead_low} and {dead_high}")
        self.dead_low, self.dead_high = dead_low, dead_high

    def effective_sign(self, u):
        """Sign of what each actuator does: -1, 0 or +1 per dimension of ``u`` (nu,)."""
        s = np.sign(u)
        if self.dead_low is not None:
            s[(u >= self.dead_low) & (u <= self.dead_high)] = 0.0
        return s

    def agreement(self, u_user, u_opt):
        """Per dimension, whether the user's input lies in u*'s half-plane: bool (nu,)."""
        return self.effective_sign(np.asarray(u_user, float)) == self.effective_sign(
            np.asarray(u_opt, float)
        )

    def __call__(self, u_user, u_opt):
        """The applied input (nu,) from the user's ``u_user`` (nu,) and the optimal ``u_opt``."""
        u_user = np.asarray(u_user, dtype=float)
        u_opt = np.asarray(u_opt, dtype=float)
        if u_user.shape != u_opt.shape:
            raise ValueError(
                f"u_user and u_opt must have the same shape, got {u_user.shape} and {u_opt.shape}"
            )
        return self._apply(u_user, u_opt)

    def _options(self):
        return {}

    @property
    def spec(self):
        """The registry spec of this gate, e.g. ``"magnitude:delta=0.3"``."""
        opts = self._options()
        return self.name + (":" + ",".join(f"{k}={v}" for k, v in opts.items()) if opts else "")

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(f'{k}={v}' for k, v in self._options().items())})"


@REGISTRY.register("half-plane")
class HalfPlane(Gate):
    """The paper's rule: pass the user's value where it has u*'s sign, send 0 elsewhere."""

    name = "half-plane"

    def _apply(self, u_user, u_opt):
        return np.where(self.agreement(u_user, u_opt), u_user, 0.0)


@REGISTRY.register("magnitude")
class Magnitude(Gate):
    """Project the user's input into the box [u* - delta, u* + delta].

    Parameters
    ----------
    delta : float
        Half-width of the box (>= 0); 0 is full autonomy, large values pass the user.
    """

    name = "magnitude"

    def __init__(self, delta=0.3, **dead_zones):
        super().__init__(**dead_zones)
        self.delta = float(check_scalar(delta, "delta", low=0.0))

    def _apply(self, u_user, u_opt):
        return np.clip(u_user, u_opt - self.delta, u_opt + self.delta)

    def _options(self):
        return {"delta": self.delta}


@REGISTRY.register("replace")
class Replace(Gate):
    """Pass the user's value where it has u*'s sign; elsewhere send u* instead."""

    name = "replace"

    def _apply(self, u_user, u_opt):
        return np.where(self.agreement(u_user, u_opt), u_user, u_opt)


@REGISTRY.register("blend")
class Blend(Gate):
    """Linear arbitration alpha u* + (1 - alpha) u_user, alpha in [0, 1]."""

    name = "blend"

    def __init__(self, alpha=0.5, **dead_zones):
        super().__init__(**dead_zones)
        self.alpha = float(check_scalar(alpha, "alpha", low=0.0, high=1.0))

    def _apply(self, u_user, u_opt):
        return self.alpha * u_opt + (1.0 - self.alpha) * u_user

    def _options(self):
        return {"alpha": self.alpha}


@REGISTRY.register("user-only")
class UserOnly(Gate):
    """No assistance: the user's input is applied as is (the User Control paradigm)."""

    name = "user-only"

    def _apply(self, u_user, u_opt):
        return u_user.copy()


@REGISTRY.register("autonomy")
class Autonomy(Gate):
    """Full autonomy: u* is applied and the user's input is ignored."""

    name = "autonomy"

    def _apply(self, u_user, u_opt):
        return u_opt.copy()


def get(spec, **overrides):
    """Build a gate from a spec string: ``get("magnitude:delta=0.3", dead_low=..., ...)``."""
    return REGISTRY.get(spec, **overrides)


def names():
    """Registered gate names."""
    return REGISTRY.names()
