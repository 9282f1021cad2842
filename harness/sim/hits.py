"""What a ray hit: the hit classes every backend reports (``World.ray_cast``).

A module of its own, importing nothing, so that both the world interface
(:mod:`harness.sim.physics`) and the camera (:mod:`harness.sim.camera`), which
labels pixels by what their column's ray hit, take the codes from one place
without importing each other.
"""

HIT_NONE, HIT_WALL, HIT_BARRIER, HIT_ROBOT, HIT_BODY = range(5)
HIT_NAMES = ("none", "wall", "barrier", "robot", "body")
