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
    "Gate",
    "HalfPlane",
    "Magnitude",
    "Replace",
    "Blend",
    "UserOnly",
    "Autonomy",
    "get",
    "names",
    "REGISTRY",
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
        if dead_low is not None:
            self._lo, self._hi = dead_low.tolist(), dead_high.tolist()

    def _signs(self, values):
        """Effective signs (-1, 0, 1) of a list of floats, one per input."""
        if self.dead_low is None:
            return [(v > 0) - (v < 0) for v in values]
        return [
            0 if lo <= v <= hi else (v > 0) - (v < 0)
            for v, lo, hi in zip(values, self._lo, self._hi)
        ]

    def effective_sign(self, u):
        """Sign of what each actuator does: -1, 0 or +1 per dimension of ``u`` (nu,)."""
        return np.array(self._signs(np.asarray(u, dtype=float).tolist()), dtype=float)

    def agreement(self, u_user, u_opt):
        """Per dimension, whether the user's input lies in u*'s half-plane: bool (nu,)."""
        return self.effective_sign(u_user) == self.effective_sign(u_opt)

    def __call__(self, u_user, u_opt):
        """The applied input (nu,) from the user's ``u_user`` (nu,) and the optimal ``u_opt``."""
        u_user = np.asarray(u_user, dtype=float)
        u_opt = np.asarray(u_opt, dtype=float)
        if u_user.shape != u_opt.shape or u_user.ndim != 1:
            raise ValueError(
                "u_user and u_opt must be vectors of the same shape (nu,), got "
                f"{u_user.shape} and {u_opt.shape}"
            )
        return self.apply(u_user, u_opt)[0]

    def apply(self, u_user, u_opt):
        """The applied input and the per-dimension agreement, computed once for both.

        ``u_user`` and ``u_opt`` must already be float vectors of one shape (nu,); no checks
        are made (:meth:`__call__` makes them).

        Returns
        -------
        u_applied : ndarray, (nu,)
        agree : ndarray of bool, (nu,)
        """
        u, agree = self.apply_list(u_user.tolist(), u_opt.tolist())
        return np.array(u), np.array(agree)

    def apply_list(self, u_user, u_opt):
        """:meth:`apply` on lists of floats, returning lists: the shared-control step's hot
        path. The rule runs on Python floats, which for the handful of inputs a machine has is
        several times faster than numpy calls."""
        agree = [a == b for a, b in zip(self._signs(u_user), self._signs(u_opt))]
        rule = self._rule
        return [rule(a, b, g) for a, b, g in zip(u_user, u_opt, agree)], agree

    def apply_array(self, u_user, u_opt):
        """:meth:`apply` on a batch: ``u_user``, ``u_opt`` float arrays (k, nu), one row per
        system (the study flies many trials at once); returns ``u_applied`` (k, nu) and
        ``agree`` bool (k, nu), row ``i`` equal to :meth:`apply` on row ``i``."""
        agree = self._signs_array(u_user) == self._signs_array(u_opt)
        return self._rule_array(u_user, u_opt, agree), agree

    def _rule_array(self, user, opt, agree):
        # the rule on arrays; the built-in gates override this with numpy expressions
        rule = np.frompyfunc(self._rule, 3, 1)
        return rule(user, opt, agree).astype(float)

    def _signs_array(self, u):
        sign = np.sign(u)
        sign[np.isnan(u)] = 0.0  # as _signs: NaN is neither > 0 nor < 0
        if self.dead_low is None:
            return sign
        return np.where((u >= self.dead_low) & (u <= self.dead_high), 0.0, sign)

    def _options(self):
        return {}

    @property
    def spec(self):
        """The registry spec of this gate, e.g. ``"magnitude:delta=0.3"`` (the dead zones are
        not part of it: pass them to :func:`get` again)."""
        opts = self._options()
        return self.name + (":" + ",".join(f"{k}={v}" for k, v in opts.items()) if opts else "")

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(f'{k}={v}' for k, v in self._options().items())})"


@REGISTRY.register("half-plane")
class HalfPlane(Gate):
    """The paper's rule: pass the user's value where it has u*'s sign, send 0 elsewhere."""

    name = "half-plane"

    @staticmethod
    def _rule(user, opt, agree):
        return user if agree else 0.0

    @staticmethod
    def _rule_array(user, opt, agree):
        return np.where(agree, user, 0.0)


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

    def _rule(self, user, opt, agree):
        return min(max(user, opt - self.delta), opt + self.delta)

    def _rule_array(self, user, opt, agree):
        return np.minimum(np.maximum(user, opt - self.delta), opt + self.delta)

    def _options(self):
        return {"delta": self.delta}


@REGISTRY.register("replace")
class Replace(Gate):
    """Pass the user's value where it has u*'s sign; elsewhere send u* instead."""

    name = "replace"

    @staticmethod
    def _rule(user, opt, agree):
        return user if agree else opt

    @staticmethod
    def _rule_array(user, opt, agree):
        return np.where(agree, user, opt)


@REGISTRY.register("blend")
class Blend(Gate):
    """Linear arbitration alpha u* + (1 - alpha) u_user, alpha in [0, 1]."""

    name = "blend"

    def __init__(self, alpha=0.5, **dead_zones):
        super().__init__(**dead_zones)
        self.alpha = float(check_scalar(alpha, "alpha", low=0.0, high=1.0))

    def _rule(self, user, opt, agree):
        return self.alpha * opt + (1.0 - self.alpha) * user

    def _rule_array(self, user, opt, agree):
        return self.alpha * opt + (1.0 - self.alpha) * user

    def _options(self):
        return {"alpha": self.alpha}


@REGISTRY.register("user-only")
class UserOnly(Gate):
    """No assistance: the user's input is applied as is (the User Control paradigm)."""

    name = "user-only"

    @staticmethod
    def _rule(user, opt, agree):
        return user

    @staticmethod
    def _rule_array(user, opt, agree):
        return user.copy()


@REGISTRY.register("autonomy")
class Autonomy(Gate):
    """Full autonomy: u* is applied and the user's input is ignored."""

    name = "autonomy"

    @staticmethod
    def _rule(user, opt, agree):
        return opt

    @staticmethod
    def _rule_array(user, opt, agree):
        return opt.copy()


def get(spec, **overrides):
    """Build a gate from a spec string: ``get("magnitude:delta=0.3", dead_low=..., ...)``."""
    return REGISTRY.get(spec, **overrides)


def names():
    """Registered gate names."""
    return REGISTRY.names()
