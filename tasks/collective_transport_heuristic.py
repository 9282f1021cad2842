"""The scripted heuristic of ``collective_transport``: a policy object with its own memory.

A scripted swarm with privileged state (poses of robots and food, the
obstacles' map): the swarm splits into four groups by where robots stand in the
nest at the start (the policy's memory), one per food item. Each group keeps
its robots' order round its food, sends them round it (two lanes, never across
it) to slots in two rows on its back arc relative to the nest, and pushes; a
group whose food is in helps at the nearest food item still out. Each item is
pushed to a spot of its own 3.6 m from the nest centre (with obstacles: to the
centre, first round the obstacle's end that has more room). Once all food is in (seen only
where the episode goes on: ``end_on_success=false``) every robot holds. Results: the task's
docstring (tasks/collective_transport.py) and docs/reference-results.md.
"""

from __future__ import annotations

import math

import numpy as np

from harness.heuristic import HeuristicPolicy
from tasks.collective_transport import (FOOD_ANGLES_DEG, FOOD_SIZE, FORWARD, N_FOOD, NEST_CENTER,
                                        OBSTACLE_RADIUS, OBSTACLE_T, ROBOT_RADIUS, ROTATE_LEFT,
                                        ROTATE_RIGHT, STAY)


class CollectiveTransportHeuristic(HeuristicPolicy):
    """Four groups, one per food item, each pushing its item into the nest."""

    def reset(self, env):
        """Split the swarm into four groups, one per food item, by where robots stand in the
        nest, so groups leave it without crossing."""
        rel = env.world.robot_positions() - NEST_CENTER
        order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]) % (2 * np.pi), kind="stable")
        self._group = np.empty(env.cfg.n_robots, int)
        for k, members in enumerate(np.array_split(order, N_FOOD)):
            self._group[members] = k

    def actions(self, env):
        """Each group gets behind its food item relative to the nest and pushes it there;
        once its food is in, a group helps at the food item nearest to it that is not; once
        all food is in, every robot holds (stays, or turns on the spot)."""
        c, w = env.cfg, env.world
        pos, head = w.robot_positions(), w.robot_headings()
        food = w.body_positions()
        d = self._waypoints(env.obstacles, food) - food
        d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-9
        to_nest = np.linalg.norm(food - NEST_CENTER, axis=1)
        parked = to_nest < HEURISTIC_PARK
        g = self._group.copy()
        # All food in (seen only where the episode goes on, end_on_success=false): hold, so no
        # group walks through the nest to an item not yet parked and shoves the others out.
        if parked.all() or (to_nest <= c.in_nest_distance).all():
            return {a: STAY if c.stay_action else ROTATE_LEFT for a in env.agents}
        if parked.any():
            left = np.flatnonzero(~parked)
            near = left[np.argmin(np.linalg.norm(pos[:, None] - food[None, left], axis=2), axis=1)]
            g = np.where(parked[g], near, g)
        f, back = food[g], -d[g]
        rel = pos - f
        dist = np.linalg.norm(rel, axis=1) + 1e-9
        radial = rel / dist[:, None]
        # angle of each robot round its food, from straight behind it (counter-clockwise +)
        around = np.arctan2(back[:, 0] * radial[:, 1] - back[:, 1] * radial[:, 0],
                            np.einsum("nk,nk->n", back, radial))
        slot_angle, slot_row = np.zeros(len(pos)), np.zeros(len(pos))
        for k in np.unique(g):
            members = np.flatnonzero(g == k)
            members = members[np.argsort(around[members], kind="stable")]
            # Robots keep their order round the food (none crosses another on the way);
            # alternate ones take the second row, which pushes the first.
            row = np.arange(len(members)) % 2
            for r in (0, 1):
                m = members[row == r]
                spread = SLOT_SPREAD if r == 0 else SLOT_SPREAD * 0.7
                slot_angle[m] = np.radians(np.linspace(-spread, spread, len(m)) if len(m) > 1 else [0.0])
            slot_row[members] = row
        reach = FOOD_SIZE / 2 + ROBOT_RADIUS
        ca, sa = np.cos(slot_angle), np.sin(slot_angle)
        slot_dir = np.stack([ca * back[:, 0] - sa * back[:, 1], sa * back[:, 0] + ca * back[:, 1]], axis=1)
        slot_r = reach + 0.15 + 1.1 * slot_row
        slot = f + slot_dir * slot_r[:, None]
        err = (slot_angle - around + np.pi) % (2 * np.pi) - np.pi
        at_slot = (np.abs(err) < math.radians(20)) & (dist < slot_r + 0.6)
        push = -radial - back
        # On the way to the slot, circle round the food (each row in its own lane) rather
        # than through it or across the back arc.
        to_slot = slot - pos
        seg = np.linalg.norm(to_slot, axis=1) + 1e-9
        u = to_slot / seg[:, None]
        proj = np.clip(np.einsum("nk,nk->n", f - pos, u), 0, seg)
        blocked = np.linalg.norm(pos + u * proj[:, None] - f, axis=1) < reach + 0.2
        round_ = blocked | ((np.abs(err) > math.radians(25)) & (dist < slot_r + 1.5))
        tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1) * np.sign(err)[:, None]
        orbit = tangent + radial * np.clip(2.0 * (slot_r + 0.3 - dist), -1, 1)[:, None]
        want = np.where(at_slot[:, None], push, np.where(round_[:, None], orbit, to_slot))
        want = self._avoid_obstacles(env.obstacles, pos, want)
        acts = _steer(want, head)
        return {a: int(acts[i]) for i, a in enumerate(env.agents)}

    def _waypoints(self, obstacles, food):
        """Where each food item is pushed to: the nest, or first round the end of an obstacle
        that its straight way to the nest runs into."""
        # Food round an obstacle arrives in a neighbour's quadrant, so there each item is
        # pushed to the nest centre instead of its own spot (it tried worse: 1 of seeds 0-4).
        goal = NEST_CENTER + (PARK_SPOTS if not obstacles else np.zeros_like(PARK_SPOTS))
        for centre, axis, half, side in obstacles:
            normal = (centre - NEST_CENTER) / np.linalg.norm(centre - NEST_CENTER)
            out = (food - NEST_CENTER) @ normal
            lateral = (food - NEST_CENTER) @ axis
            # where the straight way to the nest crosses the obstacle's line
            cross = lateral * OBSTACLE_RADIUS / np.maximum(out, 1e-9)
            clear = half + FOOD_SIZE / 2 + 2.0
            screened = (out > OBSTACLE_RADIUS - OBSTACLE_T / 2) & (np.abs(cross) < half + FOOD_SIZE / 2 + 0.5)
            # the preferred side, unless the food already lies beyond the other end
            sign = np.where(np.abs(lateral) > half, np.sign(lateral), side)
            end = centre + axis * (sign * clear)[:, None]
            goal = np.where(screened[:, None], end, goal)
        return goal

    def _avoid_obstacles(self, obstacles, pos, want):
        """Robots walking into an obstacle slide along it instead."""
        for centre, axis, half, _ in obstacles:
            normal = np.array([-axis[1], axis[0]])
            rel = pos - centre
            near = ((np.abs(rel @ normal) < OBSTACLE_T / 2 + ROBOT_RADIUS + 0.4)
                    & (np.abs(rel @ axis) < half + ROBOT_RADIUS))
            fix = near & ((want @ normal) * np.sign(rel @ normal) < 0)
            if fix.any():
                along = want @ axis
                along = np.where(np.abs(along) < 1e-3, 1.0, along)
                want = np.where(fix[:, None], along[:, None] * axis, want)
        return want


# Heuristic: a food item this close to the nest centre is left where it is (four items
# of 5 m fit in the 5 m nest at about 3.5 m from its centre).
HEURISTIC_PARK = 4.0
# Each food item is pushed toward its own spot in the nest, in its own quadrant, so the
# first one in does not end up in the middle, in the way of the others.
_BASE = np.radians(FOOD_ANGLES_DEG)
PARK_SPOTS = 3.6 * np.stack([np.cos(_BASE), np.sin(_BASE)], axis=1)
SLOT_SPREAD = 55.0   # degrees either side of straight behind the food


def _steer(want, head):
    """Differential-drive actions along ``want`` (world frame): turn toward it, forward
    once within 20° of it."""
    err = (np.arctan2(want[:, 1], want[:, 0]) - head + np.pi) % (2 * np.pi) - np.pi
    acts = np.where(np.abs(err) < math.radians(20), FORWARD, np.where(err > 0, ROTATE_LEFT, ROTATE_RIGHT))
    return acts
