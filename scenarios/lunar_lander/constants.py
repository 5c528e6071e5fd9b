"""Constants of the lunar lander, in world units (metres, kilograms, seconds) unless named _PX.

The numbers are those of the classic Box2D lander (Gymnasium's ``LunarLander``): pixel
dimensions divided by :data:`SCALE`, see ../shared/reference/lunar_lander.md.
"""

__all__ = [
    "SCALE", "FPS", "DT", "VIEWPORT_W_PX", "VIEWPORT_H_PX", "W", "H", "GRAVITY",
    "HULL_POLY", "HULL_DENSITY", "HULL_FRICTION", "LEG_HALF_W", "LEG_HALF_H", "LEG_DENSITY",
    "LEG_AWAY", "LEG_DOWN", "LEG_SIGNS", "LEG_MOTOR_TORQUE", "LEG_MOTOR_SPEED", "LEG_START_ANGLE",
    "LEG_LIMITS",
    "LEG_REST_ANGLE", "MAIN_ENGINE_POWER", "SIDE_ENGINE_POWER", "MAIN_ENGINE_Y", "SIDE_ENGINE_AWAY",
    "SIDE_ENGINE_HEIGHT", "SIDE_ENGINE_TIP", "MAIN_DEAD_HIGH", "SIDE_DEAD", "INITIAL_FORCE",
    "START_X", "START_Y", "START_NOISE_XY", "START_NOISE_ANGLE", "CHUNKS", "TERRAIN_FRICTION",
    "HELIPAD_X1", "HELIPAD_X2", "HELIPAD_Y", "WIND_POWER", "TURBULENCE_POWER", "ITERATIONS",
    "GOAL", "GOAL_RADIUS", "MAX_STEPS", "SUCCESS_DIST", "SUCCESS_VX", "SUCCESS_VY",
    "SUCCESS_OMEGA", "MAX_ITERATIONS", "MAX_EPISODE_STEPS", "MAX_SCALE", "START_Y_MAX",
    "MAX_START_SPEED", "MAX_START_RATE",
]

SCALE = 30.0                      # pixels per metre
FPS = 50
DT = 1.0 / FPS                    # s, one physics step per env.step
VIEWPORT_W_PX, VIEWPORT_H_PX = 600, 400
W = VIEWPORT_W_PX / SCALE         # 20 m
H = VIEWPORT_H_PX / SCALE         # 13.333 m
GRAVITY = -10.0                   # m/s^2, along y

# Hull: convex polygon about the body origin; its centre of mass sits 0.1013 m above it.
HULL_POLY = tuple((x / SCALE, y / SCALE)
                  for x, y in ((-14, 17), (-17, 0), (-17, -10), (17, -10), (17, 0), (14, 17)))
HULL_DENSITY = 5.0                # kg/m^2
HULL_FRICTION = 0.1

# Legs: 4 x 16 px boxes hinged at the hull origin; leg i in LEG_SIGNS has its hinge at
# (i * LEG_AWAY, LEG_DOWN) in the leg's own frame, so leg i = -1 hangs on the +x side.
LEG_HALF_W = 2 / SCALE
LEG_HALF_H = 8 / SCALE
LEG_DENSITY = 1.0
LEG_AWAY = 20 / SCALE
LEG_DOWN = 18 / SCALE
LEG_SIGNS = (-1, +1)              # the original's order: legs[0] has i = -1
LEG_MOTOR_TORQUE = 40.0           # N m
LEG_MOTOR_SPEED = 0.3             # rad/s, Box2D motor speed of leg i is +0.3 i
# Box2D measures a hinge's angle from the pose at creation, where leg i sat at 0.05 i to the
# hull, so the original's limits [0.4, 0.9] (i = -1) and [-0.9, -0.4] (i = +1) bound the leg's
# angle relative to the hull at [0.35, 0.85] and [-0.85, -0.35]; pymunk's limit takes those.
LEG_START_ANGLE = 0.05
LEG_LIMITS = tuple((lo + LEG_START_ANGLE * i, hi + LEG_START_ANGLE * i)
                   for i, (lo, hi) in zip(LEG_SIGNS, ((0.4, 0.9), (-0.9, -0.4)), strict=True))
LEG_REST_ANGLE = tuple(lo if i < 0 else hi
                       for i, (lo, hi) in zip(LEG_SIGNS, LEG_LIMITS, strict=True))

# Engines: impulse per step = power * ENGINE_POWER * (offset of the nozzle from the origin).
MAIN_ENGINE_POWER = 13.0
SIDE_ENGINE_POWER = 0.6
MAIN_ENGINE_Y = 4 / SCALE         # nozzle offset below the origin, m
SIDE_ENGINE_AWAY = 12 / SCALE     # lateral nozzle offset, m
SIDE_ENGINE_HEIGHT = 14 / SCALE   # height of the side impulse point along the body y axis
SIDE_ENGINE_TIP = 17 / SCALE      # ... and along the world x axis: the original's 17-vs-14
#                                   mismatch, kept (it makes the side torque angle dependent)
MAIN_DEAD_HIGH = 0.0              # u_main <= 0: main engine off
SIDE_DEAD = 0.5                   # |u_rot| <= 0.5: side engines off

# Episode start.
INITIAL_FORCE = 1000.0            # N, push force per axis ~ U(-F, F), for one step
START_X, START_Y = W / 2, H       # the original's start: top centre
START_NOISE_XY = 0.2              # m, the paper's fork: offset ~ U(-0.2, 0.2)
START_NOISE_ANGLE = 0.05          # rad

# Terrain: CHUNKS points, the ones around the pad flat.
CHUNKS = 11
TERRAIN_FRICTION = 0.1
HELIPAD_X1 = W / (CHUNKS - 1) * (CHUNKS // 2 - 1)   # 8 m
HELIPAD_X2 = W / (CHUNKS - 1) * (CHUNKS // 2 + 1)   # 12 m
HELIPAD_Y = H / 4                 # pad height before smoothing (smoothed: 0.99 H / 4)

WIND_POWER = 15.0                 # N, at wind=1
TURBULENCE_POWER = 1.5            # N m, at turbulence=1

# pymunk solver iterations. Box2D ran 180 velocity / 60 position iterations. With 30,
# Chipmunk's solver keeps the light legs (0.07 kg on a 4.8 kg hull) within 1 cm of their
# hinges under full thrust (fewer leave them farther off), and the hull's free flight agrees
# with 60 iterations within 1 cm (tests/scenarios/test_lander_physics.py::test_iterations_enough).
ITERATIONS = 30
# The most a LunarLander accepts: a step's cost grows with the iterations, and 1000 (four times
# Box2D's 180 + 60) still keeps a step far inside the 20 ms of real time.
MAX_ITERATIONS = 1000

# The paper's task.
GOAL = (10.0, 6.0)
GOAL_RADIUS = 1.0
MAX_STEPS = 1000
SUCCESS_DIST = 0.9
SUCCESS_VX = 1.0
SUCCESS_VY = 1.0
SUCCESS_OMEGA = 0.3

# Limits of what a LunarLander accepts. The longest episode (max_steps): 100 times the
# original's, 33 minutes of flight at 50 Hz (the participant program allocates a trial's
# arrays to the environment's max_steps).
MAX_EPISODE_STEPS = 100_000
# The largest scale of the random start, push, engine dispersion, wind and turbulence: five
# times the original's (start offsets up to 1 m and 0.25 rad, a push up to 20 m/s, wind up to
# 75 N), so the drawn start always lies in the box a given start state must lie in (below).
MAX_SCALE = 5.0

# A start state given to reset (options={"state": ...}) must lie in this box: 0 < x < W (the
# out-of-bounds rule), y at most START_Y_MAX (twice the screen's height; the original starts
# at its top edge), |theta| <= pi (every orientation once), |vx|, |vy| <= MAX_START_SPEED and
# |omega| <= MAX_START_RATE; and the hull above the terrain line (see LunarLander).
START_Y_MAX = 2.0 * H             # m
MAX_START_SPEED = 25.0            # m/s: 0.5 m a step, about half the hull's height, so that
#                                   Chipmunk's discrete collision detection cannot carry the
#                                   lander through the terrain line in one step
MAX_START_RATE = 20.0             # rad/s: the lander's farthest points, 1.2 m from the
#                                   hull's centre of mass, then move at most 0.5 m a step too
