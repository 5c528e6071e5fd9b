"""Many landers' steps at once: the arithmetic of :meth:`LanderPhysics.step
<scenarios.lunar_lander.physics.LanderPhysics.step>` on arrays (one entry per lander), and the
one loop that steps their spaces.

Every function computes, per entry, what LanderPhysics.step computes for one lander, with the
same operations in the same order, so the states are the same to the bit
(tests/scenarios/test_lander_vector.py). Transcendental functions go through Python's
``math`` module, as LanderPhysics.step does: numpy's own sin, cos and hypot may differ from
the C library's in the last bit (its SIMD sin and cos on some processors; its hypot
everywhere).
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi, lib

from scenarios.lunar_lander.constants import (
    DT,
    FPS,
    MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y,
    SIDE_ENGINE_AWAY,
    SIDE_ENGINE_HEIGHT,
    SIDE_ENGINE_POWER,
    SIDE_ENGINE_TIP,
)

__all__ = ["Spaces", "batch_iterators", "engine_forces", "libm", "states_ahead"]


def libm(f: Callable[..., float], *args: np.ndarray) -> np.ndarray:
    """``f`` (a function of ``math``) of each entry of the float arrays ``args`` (n,): the
    C library's result, as for a Python float. Returns ndarray (n,)."""
    return np.fromiter(map(f, *(a.tolist() for a in args)), float, len(args[0]))


def engine_forces(trig: np.ndarray, cog: float, main: np.ndarray, side: np.ndarray,
                  d0: np.ndarray, d1: np.ndarray,
                  gusts: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The force and torque on each hull for one step: the engines' impulses over DT (as
    LanderPhysics.step computes them), plus wind and turbulence.

    The x and y components are rows of (2, n) arrays, each computed as LanderPhysics.step
    computes it (``-cs * k`` is ``(-cs) * k``, ``oy + cs * h`` is ``oy - (-cs) * h``: the
    same rounding). An engine that is off has power 0, so its terms come out as zeros (of
    either sign) instead of being skipped: a force or torque then differs from
    LanderPhysics.step's at most in the sign of a zero, which changes nothing
    (:meth:`Spaces.step`).

    Parameters
    ----------
    trig : ndarray, (2, n)
        sin and cos of each hull's angle.
    cog : float
        Height of the hull's centre of mass above its origin, m.
    main, side : ndarray, (n,)
        Main engine powers and signed side engine powers (:func:`engines.engine_powers
        <scenarios.lunar_lander.engines.engine_powers>`).
    d0, d1 : ndarray, (n,)
        This step's nozzle dispersions, m.
    gusts : (ndarray, ndarray), each (n,), or None
        Wind force along x (N) and turbulence torque (N m); None: no wind nor turbulence
        (zeros added would change only the sign of a zero).

    Returns
    -------
    force : ndarray, (2, n)
        Force on each hull's centre of mass, N.
    tq : ndarray, (n,)
        Torque on each hull, N m.
    """
    along = trig * _FLIP                                # (sin, -cos): rotates (a, b) into
    across = trig[::-1]                                 # (cos, sin):  along a - across b
    arm = -along * cog                                  # centre of mass - origin, m
    # main engine: nozzle - origin (m), impulse (N s), angular impulse (N m s)
    nozzle = along * (MAIN_ENGINE_Y + 2.0 * d0) - across * d1
    impulse = -nozzle * (MAIN_ENGINE_POWER * main)
    lever = nozzle - arm
    ang = lever[0] * impulse[1] - lever[1] * impulse[0]
    # side engines: the side that fires, its nozzle, impulse, and where it acts
    nozzle = along * d0 - across * (3.0 * d1 + np.sign(side) * SIDE_ENGINE_AWAY)
    side_impulse = -nozzle * (SIDE_ENGINE_POWER * np.abs(side))
    lever = nozzle - along * _SIDE_POINT - arm
    ang += lever[0] * side_impulse[1] - lever[1] * side_impulse[0]
    force, tq = (impulse + side_impulse) * FPS, ang * FPS
    if gusts is not None:
        force[0] += gusts[0]
        tq += gusts[1]
    return force, tq


_FLIP = np.array([[1.0], [-1.0]])
_SIDE_POINT = np.array([[SIDE_ENGINE_TIP], [SIDE_ENGINE_HEIGHT]])   # along the body, m


_space_step, _each_body = lib.cpSpaceStep, lib.cpSpaceEachBody
_set_force, _set_torque = lib.cpBodySetForce, lib.cpBodySetTorque
_position, _velocity = lib.cpBodyGetPosition, lib.cpBodyGetVelocity
_angle, _rate = lib.cpBodyGetAngle, lib.cpBodyGetAngularVelocity


class Spaces:
    """The pymunk spaces of many landers, advanced together: :meth:`step` is the only loop
    over the landers of a vector step.

    The loop calls Chipmunk through pymunk's cffi library, on the objects pymunk made, and
    not through pymunk's Python wrappers (a ``Body`` property builds a ``Vec2d`` or checks
    its argument; ``Space.step`` runs bookkeeping that a lander's step never needs, as
    nothing is added to or removed from a space inside it). Per lander it sets the hull's
    force and torque, steps the space, and reads the hull back. With pymunk's batch
    iterators of bodies (the C functions behind ``pymunk.batch``, checked once by
    :func:`batch_iterators`) that is three C calls and no Python object: one writes the
    force and torque from a numpy array shared by all the landers, one appends the space's
    bodies to a C array shared by all the landers. Without them (a pymunk that has none, or
    ``batch=False``) it is Chipmunk's setters and four getters, which cost more per lander
    (``docs/rollout.md`` has the cost). Both give the same floats.

    Parameters
    ----------
    physics : list of LanderPhysics
    batch : bool
        Use the batch iterators if this pymunk has them (True), or the setters and getters.
    """

    def __init__(self, physics: list[Any], batch: bool = True) -> None:
        self.spaces = [p.space._space for p in physics]
        self.hulls = [p.hull._body for p in physics]
        self._batch = batch_iterators() if batch else None
        if self._batch is not None:
            bodies = self._batch.bodies(self.spaces[0])
            self._written = np.zeros((len(physics), bodies, 3))   # only hulls' rows change
            self._write = self._batch.writer(self._written)
            self._read = self._batch.reader(len(physics) * bodies)

    def step(self, landers: list[int] | None, force: np.ndarray, tq: np.ndarray) -> np.ndarray:
        """Apply each hull's force and torque and advance its space by DT.

        Where LanderPhysics.step sets no force or torque (no engine fires, no wind), they
        are zero here: +0, what Chipmunk leaves in a body after every step. (A zero of
        either sign in a force is added to gravity's component, 0 or -10 m/s^2, and changes
        nothing; a torque's, written as +0, neither.)

        Parameters
        ----------
        landers : list of int or None
            The landers to step, in order; None: all.
        force : ndarray, (2, k)
            Force on each hull, N, as :func:`engine_forces` gives it.
        tq : ndarray, (k,)
            Torque on each hull, N m.

        Returns
        -------
        ndarray, (k, 6)
            Per lander, Chipmunk's hull after the step: its origin ``(px, py)`` (m), its
            centre-of-mass velocity ``(vx, vy)`` (m/s), angle (rad) and rate (rad/s).
        """
        spaces = self.spaces if landers is None else [self.spaces[i] for i in landers]
        if self._batch is None:
            bodies = self.hulls if landers is None else [self.hulls[i] for i in landers]
            return _step_with_getters(spaces, bodies, force, tq)
        k = len(spaces)
        hulls = self._written[:k, 0]                   # the records of the hulls, in order
        fx, fy, t = self._batch.force_columns
        np.add(force[0], 0.0, out=hulls[:, fx])        # (+ 0: a zero is +0)
        np.add(force[1], 0.0, out=hulls[:, fy])
        np.add(tq, 0.0, out=hulls[:, t])
        write, read = self._write.data, self._read.data
        self._write.floats.num = self._read.floats.num = 0
        set_iterator, get_iterator, dt = self._batch.set_iterator, self._batch.get_iterator, DT
        for space in spaces:
            _each_body(space, set_iterator, write)   # force and torque, hull first
            _space_step(space, dt)
            _each_body(space, get_iterator, read)    # appends the space's bodies, hull first
        return self._read.records(k)[:, self._batch.state_columns]


def _step_with_getters(spaces, hulls, force, tq):
    """:meth:`Spaces.step` with Chipmunk's setters and getters (zeros are not set)."""
    out = []
    for space, hull, x, y, t in zip(spaces, hulls, *force.tolist(), tq.tolist()):
        if x or y:
            _set_force(hull, (x, y))
        if t:
            _set_torque(hull, t)
        _space_step(space, DT)
        p, v = _position(hull), _velocity(hull)
        out += (p.x, p.y, v.x, v.y, _angle(hull), _rate(hull))
    return np.array(out).reshape(len(spaces), 6)


class _BatchIterators:
    """pymunk's batch iterators of bodies and where their records hold what
    :meth:`Spaces.step` writes and reads (see :func:`batch_iterators`)."""

    GET = ("POSITION", "VELOCITY", "ANGLE", "ANGULAR_VELOCITY")
    SET = ("FORCE", "TORQUE")

    def __init__(self):
        self.get_fields = functools.reduce(operator.or_, (getattr(lib, f) for f in self.GET))
        self.set_fields = functools.reduce(operator.or_, (getattr(lib, f) for f in self.SET))
        self.get_iterator = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
        self.set_iterator = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
        self.state_columns = self.force_columns = None

    def reader(self, bodies):
        """The get iterator's records: a C array for ``bodies`` bodies (it grows if need
        be)."""
        return _Records(self.get_fields, ffi.gc(lib.pmFloatArrayNew(6 * bodies + 8),
                                                lib.pmFloatArrayFree))

    def writer(self, records):
        """The set iterator's records: ``records``, a float64 numpy array whose last axis
        is a body's record."""
        floats = ffi.new("pmFloatArray *")
        floats.arr = memory = ffi.from_buffer("cpFloat[]", records)
        floats.max = records.size
        return _Records(self.set_fields, floats, memory, records)

    def bodies(self, space):
        """The number of records the iterators visit in ``space`` (a Chipmunk pointer)."""
        read = self.reader(8)
        _each_body(space, self.get_iterator, read.data)
        return read.floats.num // 6


class _Records:
    """A batch iterator's argument (``data``) and its C array of records (``floats``),
    with the memory they point to kept alive."""

    def __init__(self, fields, floats, *memory):
        self.floats, self._memory = floats, memory
        self._ints = ffi.gc(lib.pmIntArrayNew(0), lib.pmIntArrayFree)
        self.data = ffi.new("pmBatchedData *")
        self.data.fields, self.data.floatArray, self.data.intArray = fields, floats, self._ints

    def records(self, k):
        """The records appended so far, one row per space of ``k``: ndarray, (k, m)."""
        return np.frombuffer(ffi.buffer(self.floats.arr, 8 * self.floats.num)).reshape(k, -1)


@functools.cache
def batch_iterators():
    """pymunk's batch iterators of bodies, checked on a space of two bodies in a known
    state: the get iterator must give their states in order of addition, the set iterator
    set the first one's force and torque alone, and the columns of each field are found so.
    None if this pymunk has no such iterators or they do something else.

    Returns
    -------
    _BatchIterators or None
    """
    try:
        batch = _BatchIterators()
    except (AttributeError, TypeError, ffi.error):
        return None
    space = pymunk.Space()
    known = (1.5, 2.5, 3.5, 4.5, 0.5, 5.5)           # px, py, vx, vy, angle, rate
    first, second = pymunk.Body(1.0, 1.0), pymunk.Body(1.0, 1.0)
    first.position, first.velocity = known[:2], known[2:4]
    first.angle, first.angular_velocity = known[4], known[5]
    space.add(first, second)
    bodies = batch.bodies(space._space)
    read = batch.reader(bodies)
    _each_body(space._space, batch.get_iterator, read.data)
    record = read.records(1)[0].tolist()
    if len(record) != 6 * bodies or sorted(record[:6]) != sorted(known) or any(record[6:]):
        return None
    batch.state_columns = np.array([record.index(v) for v in known])
    forces = np.zeros((bodies, 3))
    forces[0] = 6.5, 7.5, 8.5
    _each_body(space._space, batch.set_iterator, batch.writer(forces).data)
    got = (*first.force, first.torque)
    if sorted(got) != sorted(forces[0]) or any((*second.force, second.torque)):
        return None
    batch.force_columns = [forces[0].tolist().index(v) for v in got]
    return batch


def states_ahead(hulls: np.ndarray, cog: float,
                 before: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The states LanderPhysics.step reports, one position update ahead of Chipmunk's
    bodies (see :mod:`~scenarios.lunar_lander.physics`), from :meth:`Spaces.step`'s hulls.

    A state needs the sine and cosine of Chipmunk's angle ``a`` and of ``theta = a + omega
    DT``. The step's own position update turns a body by ``omega DT`` too, so without a
    contact (whose position correction adds to it) a hull's ``a`` is, to the bit, the
    ``theta`` of its last state: its sine and cosine are then taken from ``before``.

    Parameters
    ----------
    hulls : ndarray, (n, 6)
        ``(px, py, vx, vy, angle, rate)`` per lander.
    cog : float
        Height of the hull's centre of mass above its origin, m.
    before : ndarray, (3, n)
        ``theta``, sin and cos of ``theta`` of each lander's last state.

    Returns
    -------
    states : ndarray, (6, n)
        ``x, y, theta, vx, vy, omega`` (rows) of each lander (columns), as LanderPhysics.state.
    sn, cs : ndarray, (n,)
        sin and cos of each ``theta`` (the next step's :func:`engine_forces` needs them).
    """
    n = len(hulls)
    hull = hulls.T                                       # px, py, vx, vy, angle, rate
    states = np.empty((6, n))
    a, th = hull[4], np.add(hull[4], hull[5] * DT, out=states[2])
    sn, cs = libm(math.sin, th), libm(math.cos, th)
    sin_a, cos_a = before[1:]
    turned = a.view(np.int64) != before[0].view(np.int64)
    if turned.any():
        sin_a, cos_a = sin_a.copy(), cos_a.copy()
        sin_a[turned], cos_a[turned] = libm(math.sin, a[turned]), libm(math.cos, a[turned])
    # x = px + vx DT + (sin th - sin a) cog; y = py + vy DT - (cos th - cos a) cog, the
    # same as + (cos a - cos th) cog
    turn = np.empty((2, n))
    np.subtract(sn, sin_a, out=turn[0])
    np.subtract(cos_a, cs, out=turn[1])
    np.add(hull[:2], hull[2:4] * DT, out=states[:2])
    states[:2] += turn * cog
    states[3:] = hull[[2, 3, 5]]                         # vx, vy, omega
    return states, sn, cs
