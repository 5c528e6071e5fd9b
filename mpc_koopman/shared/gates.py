"""Gates: how the user's input and the optimal input u* combine into the applied input.

A gate is its rule on arrays of shape (k, nu), one row per system: ``Gate.rule(u_user,
u_opt, agree) -> (k, nu)``, ``agree`` (k, nu) telling where the two have the same effective
sign. :meth:`Gate.apply` computes both for k rows; ``gate(u_user, u_opt)`` for one system.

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

With ``dead_low``/``dead_high`` (a :class:`DeadZone`: per input, the interval in which its
actuator does nothing, e.g. the lander's main engine ``(-inf, 0]``, its side engines
``[-0.5, 0.5]``) the signs compare what the actuators will *do*: a value in the zone counts
as 0. Without, the raw signs are compared, as the paper did.

A gate says what it did: :meth:`Gate.explain` gives, per input, one of :data:`DECISIONS`
(``"passed"``, the user's value went through; ``"replaced"``, u* went instead; ``"blended"``,
a mix of the two; ``"limited"``, the user's value moved to the edge of a box about u*;
``"blocked"``, set to 0; ``"filtered"``, a state gate's safe input instead; ``"changed"``,
anything else a user's rule did), from the rule's own terms (its agreement, its box, its
weight), so a display only reads it (:attr:`SharedController.decision
<mpc_koopman.shared.controller.SharedController.decision>`); :meth:`Gate.decide` applies and
explains at once.

A gate is a value: its parameters are its ``__init__``'s arguments, kept under their names;
gates of one class with equal parameters are equal and hash alike, and ``get(gate.spec) ==
gate`` (the spec names every parameter set, dead zones included:
``"half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]"``). A gate called directly refuses NaN
and inf; for finite inputs every built-in gate's output is finite and lies per dimension
between ``min(u_user, u_opt, 0)`` and ``max(u_user, u_opt, 0)``. :meth:`Gate.apply` makes no
checks (:class:`~mpc_koopman.SharedController` gives it finite inputs only).
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable
from functools import cache
from typing import Any, TypeVar

import numpy as np

from mpc_koopman.core.errors import ArgumentError, DimensionError
from mpc_koopman.core.registry import Registry
from mpc_koopman.core.validation import as_array, check_dead_zones, check_scalar

__all__ = [
    "DeadZone",
    "Gate",
    "HalfPlane",
    "Magnitude",
    "Replace",
    "Blend",
    "UserOnly",
    "Autonomy",
    "get",
    "names",
    "explain_by_value",
    "REGISTRY",
    "register",
    "DECISIONS",
]

REGISTRY = Registry("gate")

_G = TypeVar("_G", bound="type[Gate]")


def register(name: str) -> Callable[[_G], _G]:
    """Class decorator: register a :class:`Gate` subclass under ``name``, which becomes its
    ``name`` (what its spec starts with), so the name is written once."""

    def add(cls: _G) -> _G:
        cls.name = name
        return REGISTRY.register(name, cls)

    return add

#: What a gate may do with one input (module docstring), in the order a display lists them.
DECISIONS = ("passed", "replaced", "blended", "limited", "blocked", "filtered", "changed")


def explain_by_value(u_user: np.ndarray, u_opt: np.ndarray, u_applied: np.ndarray) -> np.ndarray:
    """The decisions (k, nu) of a rule that does not explain itself, read from its output
    ``u_applied`` (k, nu), exactly: ``"passed"`` where it is the user's value, else
    ``"replaced"`` where it is u*'s, else ``"blocked"`` where it is 0, else ``"changed"``."""
    return np.where(u_applied == u_user, "passed",
                    np.where(u_applied == u_opt, "replaced",
                             np.where(u_applied == 0.0, "blocked", "changed")))


class DeadZone:
    """Per input, the closed interval ``[low, high]`` in which an actuator does nothing: a
    value (equal bounds, equal zones). ``low``, ``high`` (nu,): ``-inf``/``inf`` for a
    one-sided zone, no NaN, ``low <= high``; ``nu``, optional, the number of inputs.

    Raises ArgumentError or DimensionError as
    :func:`~mpc_koopman.core.validation.check_dead_zones`, and for a bound that is None.
    """

    __slots__ = ("low", "high", "_rows")

    def __init__(self, low: Any, high: Any, nu: int | None = None) -> None:
        low, high = check_dead_zones(low, high, nu)
        if low is None:
            raise ArgumentError("a DeadZone needs both bounds low and high, got None")
        low, high = low.copy(), high.copy()
        low.flags.writeable = high.flags.writeable = False
        self.low, self.high = low, high
        self._rows = low[None], high[None]  # one system's rows (1, nu): no broadcasting

    def actuated(self, U: np.ndarray) -> np.ndarray:
        """``U`` (..., nu) with every entry inside its zone set to 0: what the actuators do."""
        low, high = self._rows
        return np.where((U >= low) & (U <= high), 0.0, U)

    def signs(self, U: np.ndarray) -> np.ndarray:
        """Effective signs of ``U`` (..., nu): 0 inside the zone, else ``np.sign``."""
        low, high = self._rows
        return np.where((U >= low) & (U <= high), 0.0, np.sign(U))

    def _key(self):
        return _hashable(self.low), _hashable(self.high)

    def __eq__(self, other):
        return isinstance(other, DeadZone) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        return f"DeadZone(low={_format(self.low)}, high={_format(self.high)})"


class Gate(ABC):
    """Base class of the gates: a subclass defines :meth:`rule` and :meth:`explain`, and
    :func:`register` gives it its ``name``.

    Parameters
    ----------
    dead_low, dead_high : array_like, (nu,), optional
        The actuators' dead zones (read-only, None if not given), kept as ``dead_zone``
        (a :class:`DeadZone` or None).
    nu : int, optional
        The number of inputs, when known: the dead zones and every call are checked
        against it (and :meth:`check_nu` against a controller's).

    Raises
    ------
    ArgumentError, DimensionError
        Bad dead zones (:func:`~mpc_koopman.core.validation.check_dead_zones`) or ``nu``.
    """

    name = ""
    #: Whether the rule needs the systems' states and a model (a
    #: :class:`~mpc_koopman.shared.safety.StateGate`); every other gate's rule is on the
    #: inputs alone.
    needs_state = False

    def __init__(self, dead_low: Any = None, dead_high: Any = None, nu: int | None = None
                 ) -> None:
        if nu is not None:
            nu = int(check_scalar(nu, "nu", low=1, integer=True))
        low, high = check_dead_zones(dead_low, dead_high, nu)
        zone = self.dead_zone = None if low is None else DeadZone(low, high)
        self.dead_low: np.ndarray | None = None if zone is None else zone.low
        self.dead_high: np.ndarray | None = None if zone is None else zone.high
        self.nu = nu

    @abstractmethod
    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        """The applied inputs (k, nu) from ``u_user``, ``u_opt`` (k, nu), finite, and
        ``agree`` (k, nu) bool, where the effective signs of the two are equal."""

    def apply(self, u_user: np.ndarray, u_opt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u_applied, agree)``, (k, nu) each, for the finite float arrays ``u_user``,
        ``u_opt`` (k, nu); no checks."""
        signs = np.sign if self.dead_zone is None else self.dead_zone.signs
        agree = signs(u_user) == signs(u_opt)
        return self.rule(u_user, u_opt, agree), agree

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        """The gate's decision per input, str (k, nu), one of :data:`DECISIONS`, for the rows
        :meth:`apply` gave ``(u_applied, agree)`` on ``u_user``, ``u_opt`` (k, nu) each.

        A subclass whose rule has its own terms says so here (the built-in gates do); this
        default reads the output (:func:`explain_by_value`).
        """
        return explain_by_value(u_user, u_opt, u_applied)

    def decide(self, u_user: np.ndarray, u_opt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u_applied, decision)``, (k, nu) each, for the finite float arrays ``u_user``,
        ``u_opt`` (k, nu): :meth:`apply`'s inputs and :meth:`explain`'s decisions."""
        u, agree = self.apply(u_user, u_opt)
        return u, self.explain(u_user, u_opt, agree, u)

    def __call__(self, u_user: Any, u_opt: Any) -> np.ndarray:
        """The applied input (nu,) for one system, from finite vectors ``u_user``, ``u_opt``.

        Raises ArgumentError for a non-numeric or non-finite entry, DimensionError for
        inputs that are not vectors of one shape and of the gate's nu.
        """
        return self.apply(*self._check_call(u_user, u_opt))[0][0]

    def agreement(self, u_user: Any, u_opt: Any) -> np.ndarray:
        """Whether ``u_user`` lies in u*'s half-plane, bool (nu,); checks as :meth:`__call__`."""
        return self.apply(*self._check_call(u_user, u_opt))[1][0]

    def _check_call(self, u_user: Any, u_opt: Any) -> tuple[np.ndarray, np.ndarray]:
        """``u_user``, ``u_opt`` as finite float rows (1, nu), or raise."""
        nu = self.nu if self.dead_zone is None else len(self.dead_zone.low)
        u_user = as_array(u_user, "u_user", ndim=1)
        u_opt = as_array(u_opt, "u_opt", ndim=1)
        if u_user.shape != u_opt.shape:
            raise DimensionError(
                "u_user and u_opt must be vectors of the same shape (nu,), got "
                f"{u_user.shape} and {u_opt.shape}"
            )
        if nu is not None and len(u_user) != nu:
            raise DimensionError(f"u_user and u_opt must have shape ({nu},), got {u_user.shape}")
        return u_user[None], u_opt[None]

    def check_nu(self, nu: int) -> int:
        """Check that this gate can serve ``nu`` inputs; returns ``nu``. Raises
        DimensionError when its dead zones or its own ``nu`` are for another number."""
        if self.nu is not None and nu != self.nu:
            raise DimensionError(f"the gate was built for nu = {self.nu} inputs, not {nu}")
        if self.dead_zone is not None:
            check_dead_zones(self.dead_low, self.dead_high, nu)
        return nu

    def params(self) -> dict[str, Any]:
        """The gate's parameters, ``{name: value}`` in ``__init__``'s order (None: not set)."""
        return {name: getattr(self, name) for name in _parameters(type(self))}

    @property
    def spec(self) -> str:
        """The registry spec of this gate, every parameter that is set included, e.g.
        ``"magnitude:delta=0.3"``, ``"half-plane:dead_low=[-inf,-0.5],dead_high=[0,0.5]"``."""
        opts = ",".join(self._options())
        return self.name + (":" + opts if opts else "")

    def _options(self):
        return [f"{k}={_format(v)}" for k, v in self.params().items() if v is not None]

    def _key(self):
        return tuple((k, _hashable(v)) for k, v in self.params().items())

    def __eq__(self, other):
        return type(other) is type(self) and other._key() == self._key()

    def __hash__(self):
        return hash((type(self), self._key()))

    def __repr__(self):
        return f"{type(self).__name__}({', '.join(self._options())})"


@cache
def _parameters(cls):
    """The names of the parameters of ``cls.__init__`` (without self, *args, **kwargs)."""
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    return tuple(p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY))


def _hashable(value):
    return tuple(value.tolist()) if isinstance(value, np.ndarray) else value


def _format(value):
    """A spec value that reads back equal: ``[-inf,-0.5]``, ``0``, ``0.25``, ``1e+300``."""
    if isinstance(value, (np.ndarray, list, tuple)):
        return "[" + ",".join(_format(v) for v in np.asarray(value).tolist()) + "]"
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() and abs(value) < 1e16 else repr(value)
    return str(value)


@register("half-plane")
class HalfPlane(Gate):
    """The paper's rule: pass the user's value where it has u*'s sign, send 0 elsewhere."""

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        return np.where(agree, u_user, 0.0)

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        return np.where(agree, "passed", "blocked")


@register("magnitude")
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

    def __init__(self, delta: float = 0.3, dead_low: Any = None, dead_high: Any = None,
                 nu: int | None = None) -> None:
        super().__init__(dead_low, dead_high, nu)
        self.delta = float(check_scalar(delta, "delta", low=0.0))

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u_user, u_opt - self.delta), u_opt + self.delta)

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        inside = (u_user >= u_opt - self.delta) & (u_user <= u_opt + self.delta)
        return np.where(inside, "passed", "limited")


@register("replace")
class Replace(Gate):
    """Pass the user's value where it has u*'s sign; elsewhere send u* instead."""

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        return np.where(agree, u_user, u_opt)

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        return np.where(agree, "passed", "replaced")


@register("blend")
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

    def __init__(self, alpha: float = 0.5, dead_low: Any = None, dead_high: Any = None,
                 nu: int | None = None) -> None:
        super().__init__(dead_low, dead_high, nu)
        self.alpha = float(check_scalar(alpha, "alpha", low=0.0, high=1.0))

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        v = self.alpha * u_opt + (1.0 - self.alpha) * u_user
        return np.minimum(np.maximum(v, np.minimum(u_user, u_opt)), np.maximum(u_user, u_opt))

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        if self.alpha == 0.0:
            return np.full(np.shape(u_user), "passed")
        word = "replaced" if self.alpha == 1.0 else "blended"
        return np.where(u_user == u_opt, "passed", word)  # (equal inputs: the user's value)


@register("user-only")
class UserOnly(Gate):
    """No assistance: the user's input is applied as is (the User Control paradigm)."""

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        return u_user.copy()

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        return np.full(np.shape(u_user), "passed")


@register("autonomy")
class Autonomy(Gate):
    """Full autonomy: u* is applied and the user's input is ignored."""

    def rule(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray) -> np.ndarray:
        return u_opt.copy()

    def explain(self, u_user: np.ndarray, u_opt: np.ndarray, agree: np.ndarray,
                u_applied: np.ndarray) -> np.ndarray:
        return np.full(np.shape(u_user), "replaced")


def get(spec: str, **overrides: Any) -> Any:
    """Build a gate (a :class:`Gate`; a state gate for ``safety-filter``, ...) from a spec
    string: ``get("magnitude:delta=0.3", dead_low=..., ...)``."""
    return REGISTRY.get(spec, **overrides)


def names(needs_state: bool | None = None) -> list[str]:
    """Registered gate names, sorted; ``needs_state`` True or False: only the gates that do
    (the state gates of :mod:`~mpc_koopman.shared.safety`) or do not need the systems' states."""
    factories: dict[str, Any] = dict(REGISTRY.items())
    return [n for n in REGISTRY.names()
            if needs_state is None or factories[n].needs_state == needs_state]

