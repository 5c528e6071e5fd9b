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

Inputs and specs
----------------
A gate called directly, ``gate(u_user, u_opt)``, refuses NaN and inf with an
:class:`~mpc_koopman.errors.ArgumentError` (it never turns them into an output); for finite
inputs every built-in gate's output is finite and lies per dimension between
``min(u_user, u_opt, 0)`` and ``max(u_user, u_opt, 0)``, so inside any input box that holds
both inputs and 0. Inside :class:`~mpc_koopman.SharedController` the step's own policy applies
instead (a non-finite user input reads as 0; no u*: the fallback input). A spec such as
``"half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]"`` is checked whole before a gate is
built: an unknown name or option, a malformed option, a bad value are each one line.
"""

import numpy as np

from .errors import DimensionError
from .registry import Registry
from .validation import as_array, check_dead_zones, check_scalar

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
        Per input, the closed interval in which the actuator is off (``-inf``/``inf`` for a
        one-sided zone; no NaN). Both or neither; vectors, one entry per input.
    nu : int, optional
        The number of inputs, when known: the dead zones and every call are checked against
        it. :class:`~mpc_koopman.SharedController` checks the gate against its controller's
        nu (:meth:`check_nu`) when it is built.

    Raises
    ------
    ArgumentError, DimensionError
        Bad dead zones (see :func:`~mpc_koopman.validation.check_dead_zones`) or ``nu``.
    """

    name = ""

    def __init__(self, dead_low=None, dead_high=None, nu=None):
        if nu is not None:
            nu = int(check_scalar(nu, "nu", low=1, integer=True))
        self.dead_low, self.dead_high = check_dead_zones(dead_low, dead_high, nu)
        self.nu = nu
        if self.dead_low is not None:
            self._lo, self._hi = self.dead_low.tolist(), self.dead_high.tolist()

    def check_nu(self, nu):
        """Check that this gate can serve a system of ``nu`` inputs; returns ``nu``.

        Raises
        ------
        DimensionError
            The dead zones, or the ``nu`` the gate was built with, are for another number of
            inputs (the message names ``dead_low``/``dead_high``, expected and found lengths).
        """
        if self.nu is not None and nu != self.nu:
            raise DimensionError(f"the gate was built for nu = {self.nu} inputs, not {nu}")
        if self.dead_low is not None:
            check_dead_zones(self.dead_low, self.dead_high, nu)
        return nu

    def _signs(self, values):
        """Effective signs (-1, 0, 1) of a list of floats, one per input."""
        if self.dead_low is None:
            return [(v > 0) - (v < 0) for v in values]
        return [
            0 if lo <= v <= hi else (v > 0) - (v < 0)
            for v, lo, hi in zip(values, self._lo, self._hi)
        ]

    def _check_call(self, u_user, u_opt):
        """``u_user``, ``u_opt`` as finite float vectors of one shape (nu,), or raise."""
        nu = self.nu
        if nu is None and self.dead_low is not None:
            nu = len(self.dead_low)
        u_user = as_array(u_user, "u_user", ndim=1)
        u_opt = as_array(u_opt, "u_opt", ndim=1)
        if u_user.shape != u_opt.shape:
            raise DimensionError(
                "u_user and u_opt must be vectors of the same shape (nu,), got "
                f"{u_user.shape} and {u_opt.shape}"
            )
        if nu is not None and len(u_user) != nu:
            raise DimensionError(f"u_user and u_opt must have shape ({nu},), got {u_user.shape}")
        return u_user, u_opt

    def effective_sign(self, u):
        """Sign of what each actuator does: -1, 0 or +1 per dimension of ``u`` (nu,)."""
        u = as_array(u, "u", ndim=1, finite=False)
        if self.dead_low is not None and len(u) != len(self.dead_low):
            raise DimensionError(f"u must have shape ({len(self.dead_low)},), got {u.shape}")
        return np.array(self._signs(u.tolist()), dtype=float)

    def agreement(self, u_user, u_opt):
        """Per dimension, whether the user's input lies in u*'s half-plane: bool (nu,).

        The inputs are checked as by :meth:`__call__` (finite vectors of one shape)."""
        return self.apply(*self._check_call(u_user, u_opt))[1]

    def __call__(self, u_user, u_opt):
        """The applied input (nu,) from the user's ``u_user`` (nu,) and the optimal ``u_opt``.

        Both must be finite vectors of one shape (of length ``nu`` when the gate knows it):
        a gate called directly refuses NaN and inf (``ArgumentError``) rather than pass them
        on. (:class:`~mpc_koopman.SharedController` instead reads a non-finite user input as
        0 and falls back when u* is not finite, as its docstring says.)

        For finite inputs the output is finite and lies between ``min(u_user, u_opt, 0)``
        and ``max(u_user, u_opt, 0)`` per dimension for every built-in gate.

        Raises
        ------
        ArgumentError
            A non-numeric or non-finite entry (named, with its index).
        DimensionError
            Not vectors, of different shapes, or of another length than the gate's ``nu``.
        """
        return self.apply(*self._check_call(u_user, u_opt))[0]

    def apply(self, u_user, u_opt):
        """The applied input and the per-dimension agreement, computed once for both.

        ``u_user`` and ``u_opt`` must already be finite float vectors of one shape (nu,) (the
        dead zones' length); no checks are made (:meth:`__call__` makes them, the
        shared-control step makes its own).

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
        Half-width of the box (>= 0, finite), in input units; 0 is full autonomy, large
        values pass the user.
    dead_low, dead_high, nu :
        As for :class:`Gate`.
    """

    name = "magnitude"

    def __init__(self, delta=0.3, dead_low=None, dead_high=None, nu=None):
        super().__init__(dead_low, dead_high, nu)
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
    """Linear arbitration alpha u* + (1 - alpha) u_user, alpha in [0, 1].

    The result is kept between u_user and u* (rounding could otherwise carry a mix of two
    values near the float limit past the larger one, to inf).

    Parameters
    ----------
    alpha : float
        Weight of u*, in [0, 1]: 0 is the user alone, 1 full autonomy.
    dead_low, dead_high, nu :
        As for :class:`Gate`.
    """

    name = "blend"

    def __init__(self, alpha=0.5, dead_low=None, dead_high=None, nu=None):
        super().__init__(dead_low, dead_high, nu)
        self.alpha = float(check_scalar(alpha, "alpha", low=0.0, high=1.0))

    def _rule(self, user, opt, agree):
        v = self.alpha * opt + (1.0 - self.alpha) * user
        lo, hi = (opt, user) if opt < user else (user, opt)
        return lo if v < lo else hi if v > hi else v

    def _rule_array(self, user, opt, agree):
        v = self.alpha * opt + (1.0 - self.alpha) * user
        return np.minimum(np.maximum(v, np.minimum(user, opt)), np.maximum(user, opt))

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
