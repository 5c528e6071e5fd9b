"""The lander's physics on pymunk: hull, legs with hinges, motors and limits, terrain, engines.

Where pymunk (Chipmunk 7) differs from the original's Box2D, and what this module does about it
(each point has a test in tests/scenarios/test_lander_physics.py):

* Integration order. A Box2D step adds forces and gravity to the velocities, solves the joints
  and contacts on the velocities, then moves the bodies with the new velocities. A Chipmunk
  step first moves the bodies with the velocities it has, then adds forces and gravity and
  solves. Over many steps the two run the same sequence shifted by one position update, so
  this module keeps Chipmunk's bodies one position update behind and reports the state one
  position update ahead, ``x + v dt`` and ``theta + omega dt`` (:meth:`LanderPhysics.step`):
  that is Box2D's state. Chipmunk's next step begins with exactly that update, so contacts
  are found where Box2D finds them. The engine impulses of a step enter as a force ``J / dt``
  and torque on the hull, so that, as in Box2D, the joint solver shares them with the legs in
  the same step. (Impulses applied to the velocity before ``space.step`` would move the hull
  away from its legs before the solver sees them: the hinges stretch under full thrust.)
* Motor sign. Box2D's revolute motor drives ``w_leg - w_hull`` to ``+speed``; pymunk's
  :class:`~pymunk.SimpleMotor` drives it to ``-rate``, so the rate is the negated speed.
* Joint angles. Box2D measures a hinge's angle from the pose at creation, pymunk's
  :class:`~pymunk.RotaryLimitJoint` from zero; the limits are shifted accordingly
  (``constants.LEG_LIMITS``).
* Joint start. Box2D's legs start with their hinges apart by ``LEG_DOWN`` and its position
  solver drags them into place over the first steps; here the legs start hinged, at the angle
  where the motor holds them, which avoids Chipmunk's bias-velocity kick. The hull's motion
  differs by millimetres.
* Warm starting. Chipmunk starts each step's solve from the constraints' last impulses and
  offers no way to clear them, so a reset makes new constraints.
* Sleeping. The original ends an episode when Box2D puts the lander to sleep; Chipmunk's
  sleeping stays off (``sleep_time_threshold`` = inf, its default) and episodes end on the
  task's rules only.
* Iterations. Box2D ran 180 velocity / 60 position iterations; see ``constants.ITERATIONS``.
* Centre of mass. pymunk's ``Body.position`` is the body origin and ``Body.velocity`` the
  centre-of-mass velocity, as in Box2D, so the hull's state reads the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pymunk

from scenarios.lunar_lander.constants import (
    DT,
    FPS,
    GRAVITY,
    HULL_DENSITY,
    HULL_FRICTION,
    HULL_POLY,
    ITERATIONS,
    LEG_AWAY,
    LEG_DENSITY,
    LEG_DOWN,
    LEG_HALF_H,
    LEG_HALF_W,
    LEG_LIMITS,
    LEG_MOTOR_SPEED,
    LEG_MOTOR_TORQUE,
    LEG_REST_ANGLE,
    LEG_SIGNS,
    MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y,
    SIDE_ENGINE_AWAY,
    SIDE_ENGINE_HEIGHT,
    SIDE_ENGINE_POWER,
    SIDE_ENGINE_TIP,
    TERRAIN_FRICTION,
    W,
)

__all__ = ["LEG_BOX", "LanderPhysics", "outline"]

# Collision types: the legs are 1 + index, so a handler's data is the leg index + 1.
HULL, LEG0, LEG1, GROUND = 1, 2, 3, 4
_LANDER_GROUP = 1                  # shapes of one group never collide: hull and legs


LEG_BOX = ((-LEG_HALF_W, -LEG_HALF_H), (LEG_HALF_W, -LEG_HALF_H),
           (LEG_HALF_W, LEG_HALF_H), (-LEG_HALF_W, LEG_HALF_H))   # a leg's corners, m


def _leg_poses(x, y, th):
    """``(angle, x, y)`` of each leg's centre, hinged at rest on a hull origin at (x, y, th)."""
    poses = []
    for i, rest in zip(LEG_SIGNS, LEG_REST_ANGLE, strict=True):
        a = th + rest
        ax, ay = i * LEG_AWAY, LEG_DOWN          # hinge in the leg's frame, at the hull origin
        poses.append((a, x - (math.cos(a) * ax - math.sin(a) * ay),
                      y - (math.sin(a) * ax + math.cos(a) * ay)))
    return poses


def outline(x: float, y: float, th: float) -> list[np.ndarray]:
    """The lander's shapes as placed at a start: hull origin at ``(x, y)`` m, angle ``th`` rad,
    legs hinged at rest.

    Returns
    -------
    list of ndarray, each (n_vertices, 2)
        World vertices (m) of the hull's convex polygon, then of each leg's box, in order
        around each polygon.
    """
    def place(vertices, cx, cy, angle):
        c, s = math.cos(angle), math.sin(angle)
        return np.array([(cx + c * vx - s * vy, cy + s * vx + c * vy) for vx, vy in vertices])

    return [place(HULL_POLY, x, y, th)] + [place(LEG_BOX, px, py, a)
                                           for a, px, py in _leg_poses(x, y, th)]


class LanderPhysics:
    """The pymunk world of one lander, reused across episodes.

    Parameters
    ----------
    iterations : int
        Chipmunk solver iterations per step.

    Attributes
    ----------
    space : pymunk.Space
    hull : pymunk.Body
    legs : tuple of pymunk.Body
        In the original's order: ``legs[0]`` hangs on the hull's +x side.
    ground : list of pymunk.Segment
        The terrain line's segments followed by the floor at y = 0.
    state : tuple of float
        ``(x, y, theta, vx, vy, omega)`` of the hull after the last step or reset: body
        origin (m), angle (rad, counter-clockwise), centre-of-mass velocity (m/s), rate (rad/s).
    hull_contact : bool
        The hull has touched the ground since the last reset.
    leg_contacts : list of int
        Per leg, the number of ground segments it touches now.
    on_contact : callable or None
        Called (without arguments) whenever a ground contact begins or ends: inside
        ``space.step``, or as a reset takes the shapes out of the space (its clearing of the
        counters calls nothing). None, the default, calls nothing; the vector environment
        reads the contacts of only the landers it names.
    flames : list
        The engine impulses of the last step as ``(px, py, jx, jy, power)`` tuples: world
        point (m), impulse on the hull (N s) and power in (0.5, 1]; used by the renderer.
    """

    def __init__(self, iterations: int = ITERATIONS) -> None:
        space = pymunk.Space()
        space.iterations = iterations
        space.gravity = (0.0, GRAVITY)
        # space.sleep_time_threshold stays inf: no sleeping (see the module docstring)
        self.space = space

        lander_filter = pymunk.ShapeFilter(group=_LANDER_GROUP)
        hull = pymunk.Body()
        hull_shape = pymunk.Poly(hull, HULL_POLY)
        hull_shape.density = HULL_DENSITY
        hull_shape.friction = HULL_FRICTION
        hull_shape.elasticity = 0.0
        hull_shape.filter = lander_filter
        hull_shape.collision_type = HULL
        space.add(hull, hull_shape)
        self.hull, self._shapes = hull, [hull_shape]

        legs = []
        for k in range(len(LEG_SIGNS)):
            leg = pymunk.Body()
            shape = pymunk.Poly.create_box(leg, (2 * LEG_HALF_W, 2 * LEG_HALF_H))
            shape.density = LEG_DENSITY
            shape.elasticity = 0.0
            shape.filter = lander_filter
            shape.collision_type = LEG0 + k
            space.add(leg, shape)
            legs.append(leg)
            self._shapes.append(shape)
        self.legs = tuple(legs)
        self.joints: list[Any] = []

        # Placeholder segments; reset() moves them onto the episode's terrain.
        self.ground = []
        for _ in range(11):
            seg = pymunk.Segment(space.static_body, (0.0, 0.0), (W, 0.0), 0.0)
            seg.friction = TERRAIN_FRICTION
            seg.collision_type = GROUND
            self.ground.append(seg)
        space.add(*self.ground)

        space.on_collision(HULL, GROUND, begin=self._hull_begin)
        for k in range(2):
            space.on_collision(LEG0 + k, GROUND, begin=self._leg_begin,
                               separate=self._leg_separate, data=k)

        self.mass = hull.mass
        self.moment = hull.moment                  # about the centre of mass
        self.cog = float(hull.center_of_gravity.y)  # m above the origin (x is 0 by symmetry)
        self.hull_contact = False
        self.leg_contacts = [0, 0]
        self.on_contact: Any = None
        self.flames: list[tuple[float, float, float, float, float]] = []
        self.state = (0.0,) * 6

    def _add_joints(self):
        """(Re)create each leg's hinge, motor and angle limit.

        Chipmunk warm-starts every constraint with the impulse it applied in the last step and
        has no way to clear it, so a reset makes new constraints rather than carry the last
        episode's impulses into the first step.
        """
        self.space.remove(*self.joints)
        self.joints = []
        for leg, i, (lo, hi) in zip(self.legs, LEG_SIGNS, LEG_LIMITS, strict=False):
            hinge = pymunk.PivotJoint(self.hull, leg, (0.0, 0.0), (i * LEG_AWAY, LEG_DOWN))
            hinge.collide_bodies = False
            motor = pymunk.SimpleMotor(self.hull, leg, -LEG_MOTOR_SPEED * i)  # sign: see above
            motor.max_force = LEG_MOTOR_TORQUE
            limit = pymunk.RotaryLimitJoint(self.hull, leg, lo, hi)
            self.joints += [hinge, motor, limit]
        self.space.add(*self.joints)

    # Contact callbacks: pymunk calls them from inside space.step.
    def _hull_begin(self, arbiter, space, data):
        self.hull_contact = True
        if self.on_contact is not None:
            self.on_contact()

    def _leg_begin(self, arbiter, space, k):
        self.leg_contacts[k] += 1
        if self.on_contact is not None:
            self.on_contact()

    def _leg_separate(self, arbiter, space, k):
        if self.leg_contacts[k]:
            self.leg_contacts[k] -= 1
            if self.on_contact is not None:
                self.on_contact()

    def reset(self, xs: np.ndarray, ys: np.ndarray, state: Any) -> None:
        """Lay the terrain and put the lander at a state, its legs at rest.

        Parameters
        ----------
        xs, ys : array_like, (n_points,)
            Terrain line, m; at most 11 points (10 segments).
        state : sequence of float, (6,)
            ``(x, y, theta, vx, vy, omega)`` of the hull as in :attr:`state`. The legs move
            rigidly with the hull.
        """
        # Every shape leaves the space and comes back once the lander stands at the new start:
        # that drops the last episode's contacts (pymunk calls the separate callbacks on
        # removal, so the counters start from zero) and builds the collision indexes afresh,
        # in one order, from the new positions. Indexes updated in place keep a shape of the
        # last episode's, and the order in which they yield contact pairs, hence the solver's
        # result at the first contact, would depend on the episodes flown before.
        self.space.remove(*self._shapes, *self.ground)
        self._add_joints()
        self.hull_contact = False
        self.leg_contacts = [0, 0]
        self.flames = []

        points = [(float(x), float(y)) for x, y in zip(xs, ys, strict=False)]
        segments = list(zip(points[:-1], points[1:], strict=False)) + [((0.0, 0.0), (W, 0.0))]
        padded = segments + [segments[-1]] * (len(self.ground) - len(segments))
        for seg, (a, b) in zip(self.ground, padded, strict=True):
            seg.unsafe_set_endpoints(a, b)
        self._place(state)
        self.space.add(*self.ground, *self._shapes)

    def set_state(self, state: Any) -> None:
        """Put the hull at ``state`` (see :attr:`state`) and the legs hinged at rest on it.

        The bodies are placed one position update behind the state, as :meth:`step` keeps them.
        """
        self._place(state)
        for body in (self.hull, *self.legs):
            self.space.reindex_shapes_for_body(body)

    def _place(self, state):
        """:meth:`set_state` without telling the collision index (reset re-adds the shapes)."""
        x, y, th, vx, vy, w = (float(v) for v in state)
        cog = self.cog
        cgx, cgy = x - math.sin(th) * cog, y + math.cos(th) * cog   # centre of mass
        bodies = [(self.hull, th, cgx, cgy, vx, vy, cog)]
        for leg, (a, px, py) in zip(self.legs, _leg_poses(x, y, th), strict=True):
            bodies.append((leg, a, px, py, vx - w * (py - cgy), vy + w * (px - cgx), 0.0))
        for body, angle, bx, by, bvx, bvy, c in bodies:
            # A contact's position correction of the last step waits in the body (Chipmunk's
            # v_bias, w_bias) to be added to the next position update; a zero-length update
            # spends it, so an episode does not inherit the last one's ground contact.
            pymunk.Body.update_position(body, 0.0)
            # Chipmunk turns a body about its centre of mass: set the angle, then the origin.
            angle -= w * DT
            body.angle = angle
            body.position = (bx - bvx * DT + math.sin(angle) * c,
                             by - bvy * DT - math.cos(angle) * c)
            body.velocity = (bvx, bvy)
            body.angular_velocity = w
        self.state = (x, y, th, vx, vy, w)

    def step(self, main: float, side: float, d0: float = 0.0, d1: float = 0.0,
             force_x: float = 0.0, torque: float = 0.0) -> tuple[float, ...]:
        """Fire the engines, apply wind, advance one step of DT under gravity.

        Parameters
        ----------
        main : float
            Main engine power, 0 (off) or in [0.5, 1] (see :func:`engines.main_power`).
        side : float
            Signed side engine power, 0 (off) or ``sign * [0.5, 1]``
            (see :func:`engines.side_power`).
        d0, d1 : float
            This step's dispersion of the nozzle positions, m (the original: U(-1, 1) / SCALE).
        force_x, torque : float
            Wind force along x (N) and turbulence torque (N m) on the hull for this step.

        Returns
        -------
        tuple of float, (6,)
            The new :attr:`state`.
        """
        x, y, th, vx, vy, w = self.state
        sn, cs = math.sin(th), math.cos(th)
        # An impulse J at point P gives the hull dv = J / m and dw = (P - C) x J / I, with C the
        # world centre of mass; the points are measured from the body origin.
        cgx, cgy = -sn * self.cog, cs * self.cog     # C - origin
        jx = jy = ang = 0.0
        flames = []
        if main:
            k = MAIN_ENGINE_Y + 2.0 * d0
            ox = sn * k - cs * d1
            oy = -cs * k - sn * d1
            f = MAIN_ENGINE_POWER * main
            jx, jy = -ox * f, -oy * f
            ang = (ox - cgx) * jy - (oy - cgy) * jx
            flames.append((x + ox, y + oy, jx, jy, main))
        if side:
            power, direction = (side, 1.0) if side > 0.0 else (-side, -1.0)
            k = 3.0 * d1 + direction * SIDE_ENGINE_AWAY
            ox = sn * d0 - cs * k
            oy = -cs * d0 - sn * k
            f = SIDE_ENGINE_POWER * power
            sx, sy = -ox * f, -oy * f
            rx = ox - sn * SIDE_ENGINE_TIP - cgx
            ry = oy + cs * SIDE_ENGINE_HEIGHT - cgy
            ang += rx * sy - ry * sx
            jx += sx
            jy += sy
            flames.append((x + rx + cgx, y + ry + cgy, sx, sy, power))
        self.flames = flames

        hull = self.hull
        if jx or jy or force_x:
            hull.force = (jx * FPS + force_x, jy * FPS)
        if ang or torque:
            hull.torque = ang * FPS + torque
        self.space.step(DT)

        # One position update ahead of Chipmunk's bodies: Box2D's state (see the docstring).
        # Chipmunk moves the centre of mass and turns the body about it.
        px, py = hull.position
        vx, vy = hull.velocity
        w = hull.angular_velocity
        a = hull.angle
        th = a + w * DT
        c = self.cog
        self.state = state = (px + vx * DT + (math.sin(th) - math.sin(a)) * c,
                              py + vy * DT - (math.cos(th) - math.cos(a)) * c, th, vx, vy, w)
        return state

