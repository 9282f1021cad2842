"""The simulation layer: what a physics backend implements and what every backend shares.

A backend author reads this package; tasks build worlds through it and never
import an engine.

- :mod:`~harness.sim.physics` — the interface: :class:`~harness.sim.physics.World`
  (the methods a backend implements and the checks it inherits), robot and body
  specs, zones, features, the vectorised ray cast.
- :mod:`~harness.sim.geometry` — backend-free 2D geometry: outlines, convex
  pieces, batched ray-shape intersections.
- :mod:`~harness.sim.hits` — the hit classes a ray reports.
- :mod:`~harness.sim.ballistic` — the ball's exact free flight and floor bounce,
  and its distances to walls and robots (pymunk's ball; pybullet's free phase).
- :mod:`~harness.sim.camera` — robot cameras: the ray-cast renderer and labels.
- :mod:`~harness.sim.batch` — N worlds of one layout as stacked arrays (one sensor sweep).
- :mod:`~harness.sim.compiled` — numba kernels of the same ray casts and camera (the
  ``fast`` extra), over the worlds' queries.
- :mod:`~harness.sim.render` — the top-view drawing of any world.
- :mod:`~harness.sim.window` — the live window of ``render_mode="human"``
  (pygame; none without a display); it imports nothing of the package.
- :mod:`~harness.sim.conformance` — the suite every backend must pass
  (``harness conformance NAME``).

Imports run one way: ``hits``, ``geometry`` and ``ballistic`` import nothing of the
package; ``camera`` imports ``hits``; ``render`` imports ``geometry``; ``batch`` imports
``geometry`` and ``hits``; ``compiled`` imports ``batch`` (and loads its kernels only when
asked); ``physics`` imports all of these (``compiled`` lazily: numba is optional); the
conformance suite imports ``physics`` and what it checks. Nothing is
re-exported here: import from the module that defines a name.
"""
