"""Constants of the cart-pole, in world units (metres, kilograms, seconds, radians, newtons).

The physical numbers are those of Gymnasium's ``CartPole`` (its documentation and the
Barto, Sutton & Anderson system it follows): cart 1.0 kg, pole 0.1 kg, pole half-length
0.5 m, force 10 N, gravity 9.8 m/s^2, 0.02 s steps, episode bounds 2.4 m and 12 degrees, a
start drawn uniformly in +-0.05 on every state entry. The pole is a uniform rod of length
``2 * POLE_HALF_LENGTH`` pinned at its end, which is what Florian's equations (the ones
Gymnasium integrates, with their factor 4/3) describe.
"""

import math
from typing import Any

__all__ = [
    "GRAVITY", "CART_MASS", "POLE_MASS", "POLE_HALF_LENGTH", "POLE_MOMENT", "FORCE_MAG",
    "FPS", "DT", "SUBSTEPS", "ITERATIONS", "MAX_SUBSTEPS", "MAX_ITERATIONS", "X_LIMIT",
    "STOP_X", "THETA_LIMIT", "START_NOISE", "MAX_SCALE", "MAX_START_SPEED", "MAX_START_RATE",
    "GOAL_X", "TASKS", "CART_WIDTH", "CART_HEIGHT", "POLE_WIDTH",
]

GRAVITY = 9.8                      # m/s^2, along -y
CART_MASS = 1.0                    # kg
POLE_MASS = 0.1                    # kg
POLE_HALF_LENGTH = 0.5             # m, pivot to the pole's centre of mass (length 1 m)
POLE_MOMENT = POLE_MASS * (2 * POLE_HALF_LENGTH) ** 2 / 12   # kg m^2, uniform rod, about
#                                    its centre (4/3 m l^2 about the pivot: Florian's 4/3)
FORCE_MAG = 10.0                   # N, the force at input 1 (inputs are clipped to [-1, 1])

FPS = 50
DT = 1.0 / FPS                     # s per env.step

# pymunk substeps per env.step and solver iterations per substep. The substeps set the
# integration error, which falls as their square (physics.py): 10 keep the 1 s error from
# random starts near upright well inside the acceptance tolerance. The two joints' solve has
# converged by 5 iterations (fewer leave more error; more change nothing that matters).
# docs/cartpole.md has the measured table.
SUBSTEPS = 10
ITERATIONS = 5
MAX_SUBSTEPS = 1000                # bounds of what CartPolePhysics accepts
MAX_ITERATIONS = 1000

# The rail. Episodes end when the cart's centre leaves |x| < X_LIMIT (Gymnasium's bound);
# the end stops hold it at |x| = STOP_X, 0.2 m beyond (the cart's half-width), so they never
# act inside an episode with that bound and keep the cart on the rail without it.
X_LIMIT = 2.4                      # m
STOP_X = 2.6                       # m

THETA_LIMIT = 12 * 2 * math.pi / 360   # rad, Gymnasium's: the balance task's pole has fallen

START_NOISE = 0.05                 # each state entry of a start ~ U(-0.05, 0.05) (Gymnasium)
MAX_SCALE = 10.0                   # largest start_noise a CartPole accepts (+-0.5 per entry)

# A start state given to reset (options={"state": ...}) must lie on the rail, |theta| <= pi
# (every orientation once) and move at most this fast.
MAX_START_SPEED = 10.0             # m/s
MAX_START_RATE = 20.0              # rad/s

GOAL_X = 1.0                       # m, the balance task's goal position of the cart

# The two tasks. start: "upright" (theta ~ 0) or "hanging" (theta ~ pi); goal: the cart's
# goal position (m); theta_limit: |theta| beyond it ends the episode (None: never);
# max_steps: steps before a timeout; success: thresholds of SuccessTest (m, m/s, rad, rad/s)
# that must hold for hold_steps steps in a row.
TASKS: dict[str, dict[str, Any]] = {
    "balance": dict(start="upright", goal=GOAL_X, theta_limit=THETA_LIMIT, max_steps=500,
                    success=dict(x=0.1, x_dot=0.2, theta=0.05, theta_dot=0.3), hold_steps=25),
    "swing-up": dict(start="hanging", goal=0.0, theta_limit=None, max_steps=1000,
                     success=dict(x=0.5, x_dot=0.5, theta=0.1, theta_dot=0.5), hold_steps=100),
}

# Drawing sizes (m): Gymnasium's cart (50 x 30 px at 125 px/m) and pole width (10 px).
CART_WIDTH = 0.4
CART_HEIGHT = 0.24
POLE_WIDTH = 0.08
