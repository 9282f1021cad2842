"""The scripted heuristic of ``key_to_door``: a policy object with its own memory.

A scripted swarm (privileged state: the world's poses, the door, what is
delivered): crowd the button until the door opens, then push the food, one item
at a time, through the door into the goal. Robots jammed for a while take a few
random moves from the policy's own generator, seeded by the task every episode
(``KeyToDoor.heuristic_seed``), so an episode plays the same whoever else draws.
Results: docs/reference-results.md (earlier ones, frozen: docs/notes/2026-12-key-to-door.md,
"Anchors"); ``tests/test_key_to_door.py`` runs it.
"""

from __future__ import annotations

import math

import numpy as np

from harness.heuristic import HeuristicPolicy
from tasks.key_to_door import (BACKWARD, DOOR_WIDTH, DOOR_Y, FORWARD, INNER_WALL_X, LEFT, RIGHT, ROOM,
                               STAY, TURN_CCW, TURN_CW)


class KeyToDoorHeuristic(HeuristicPolicy):
    """Crowd the button, then push food through the door, one item at a time."""

    def reset(self, env):
        c = env.cfg
        self._aligned = np.zeros(c.n_food, bool)   # food lined up with the door (hysteresis)
        self._stuck = np.zeros(c.n_robots, int)    # steps each robot wanted to move and did not
        self._escape = np.zeros(c.n_robots, int)   # random moves left to get out of a jam
        self._banned = np.zeros(c.n_food, int)     # step until which a food item is set aside
        self._focus, self._focus_best, self._focus_since = -1, -np.inf, 0
        # The task draws this seed every episode, so the same episode gets the same draws.
        self._rng = np.random.default_rng(env.heuristic_seed)

    def actions(self, env):
        c, w = env.cfg, env.world
        pos, head = w.robot_positions(), w.robot_headings()
        n = c.n_robots
        if not env.door_open:
            button = w.zones["button"].center
            ring = 0.28 * np.stack([np.cos(2 * np.pi * np.arange(n) / max(n - 1, 1)),
                                    np.sin(2 * np.pi * np.arange(n) / max(n - 1, 1))], axis=1)
            ring[0] = 0.0
            targets = button + np.where(np.arange(n)[:, None] < 7, ring, 0.0)
            want = targets - pos
            dist = np.linalg.norm(want, axis=1)
            want = np.where(dist[:, None] > 0.05, want, 0.0)
        else:
            want = self._push_directions(env, pos)
        acts = _steer(want, head)
        # Jams: a robot that wants to move but has not for a while takes a few random
        # moves (the classic swarm escape); a generator seeded by the task keeps episodes
        # reproducible.
        moving = np.linalg.norm(w.robot_velocities(), axis=1) > 0.05
        trying = np.linalg.norm(want, axis=1) > 1e-6
        self._stuck = np.where(trying & ~moving, self._stuck + 1, 0)
        self._escape = np.where(self._stuck > 8, 6, np.maximum(self._escape - 1, 0))
        self._stuck[self._stuck > 8] = 0
        if self._escape.any():
            rnd = self._rng.integers(0, 4, n)
            acts = np.where(self._escape > 0, rnd, acts)
        return {a: int(acts[i]) for i, a in enumerate(env.agents)}

    def _push_directions(self, env, pos):
        """Wanted directions while transporting: the whole swarm works on the food item
        nearest to delivery. Robots behind it push along the line to its next waypoint;
        the others circle round it (never through it) to a place behind it."""
        c, w = env.cfg, env.world
        food = w.body_positions()
        left = np.flatnonzero(~env.delivered)
        if len(left) == 0:
            return np.zeros_like(pos)
        reach = c.food_size / 2 + c.robot_radius          # centre distance when touching
        # Delivered food still in front of the door would block the next item:
        # clear it deeper into the goal area first.
        blocking = np.flatnonzero(env.delivered & (food[:, 0] < INNER_WALL_X + 1.4)
                                  & (np.abs(food[:, 1] - DOOR_Y) < DOOR_WIDTH))
        door = np.array([INNER_WALL_X + 0.5, DOOR_Y])
        if len(blocking):
            k = blocking[0]
        else:
            cost = np.linalg.norm(door - food[left], axis=1) + 0.3 * np.linalg.norm(
                food[left] - pos.mean(axis=0), axis=1)
            cost = cost + 100.0 * (self._banned[left] > env.steps)
            k = left[int(np.argmin(cost))]
        # A focus item that makes no progress for a while (jammed against a wall or
        # another item) is set aside for a while and the swarm tries another.
        progress = -np.linalg.norm(door - food[k]) if food[k][0] < INNER_WALL_X else food[k][0]
        if k != self._focus or progress > self._focus_best + 0.1:
            self._focus, self._focus_best, self._focus_since = k, progress, env.steps
        elif env.steps - self._focus_since > 250:
            self._banned[k] = env.steps + 400
            self._focus = -1
        f = food[k]
        # Hysteresis: food counts as lined up with the door once close to the
        # door's axis in front of it, until it drifts well off that axis.
        off_axis = abs(f[1] - DOOR_Y)
        if f[0] > LINEUP[0] - 0.3 and off_axis < 0.12:
            self._aligned[k] = True
        elif off_axis > 0.35 or f[0] < LINEUP[0] - 0.6:
            self._aligned[k] = False
        d = _push_direction(f, self._aligned[k])
        # Steer round other food in the way: turn the push away from the nearest
        # item ahead within reach.
        others = np.delete(food, k, axis=0)
        if len(others):
            rel_o = others - f
            ahead = rel_o @ d
            side = rel_o @ np.array([-d[1], d[0]])
            in_way = (ahead > 0) & (ahead < AHEAD * c.food_size) & (np.abs(side) < 1.1 * c.food_size)
            if in_way.any():
                j = np.flatnonzero(in_way)[np.argmin(ahead[in_way])]
                turn = -np.sign(side[j]) if side[j] != 0 else 1.0
                a = math.radians(AVOID_DEG) * turn
                d = np.array([math.cos(a) * d[0] - math.sin(a) * d[1], math.sin(a) * d[0] + math.cos(a) * d[1]])
        perp = np.array([-d[1], d[0]])
        rel = pos - f
        dist = np.linalg.norm(rel, axis=1) + 1e-9
        radial = rel / dist[:, None]
        along, lat = rel @ d, rel @ perp
        n = len(pos)
        # Six pushers (four are needed; two spare for losses at the corners) in two
        # lanes behind the food; the rest wait further back out of the crowd.
        stage_c = f - d * (reach + 0.3)
        order = np.argsort(np.linalg.norm(pos - stage_c, axis=1), kind="stable")
        pusher = np.zeros(n, bool)
        pusher[order[:6]] = True
        lane = np.where(np.arange(n) % 2 == 0, -1.0, 1.0) * 0.17
        behind = (along < -0.5 * reach) & (np.abs(lat) < reach) & pusher
        push = d[None, :] + perp[None, :] * np.clip(3.0 * (lane - lat), -0.7, 0.7)[:, None]
        depth = np.where(pusher, reach + 0.3, reach + 1.3)
        stage = f - d * depth[:, None] + perp * np.where(pusher, lane, 2.5 * lane)[:, None]
        to_stage = stage - pos
        # Does the straight way to the staging point pass through the food?
        seg_len = np.linalg.norm(to_stage, axis=1) + 1e-9
        u = to_stage / seg_len[:, None]
        proj = np.clip(np.einsum("nk,nk->n", f - pos, u), 0, seg_len)
        closest = pos + u * proj[:, None]
        blocked = np.linalg.norm(closest - f, axis=1) < reach + 0.08
        # Circle round: tangent toward the back side, holding a small gap.
        tangent = np.stack([-radial[:, 1], radial[:, 0]], axis=1)
        tangent *= np.where(tangent @ d > 0, -1.0, 1.0)[:, None]
        orbit = tangent + radial * np.clip(3.0 * (reach + 0.15 - dist), -1, 1)[:, None]
        want = np.where(behind[:, None], push, np.where(blocked[:, None], orbit, to_stage))
        waiting = ~pusher & (np.linalg.norm(to_stage, axis=1) < 0.3)
        want[waiting] = 0.0
        return _through_door(pos, want, f)


# Heuristic: turn a push this far away from other food lying within AHEAD food
# widths ahead (60° and 1.6 did best over seeds 0-15 among 30-75° and 1.6-3).
AVOID_DEG = 60.0
AHEAD = 1.6
LINEUP = np.array([INNER_WALL_X - 1.4, DOOR_Y])   # where food is lined up with the door


def _push_direction(f, aligned):
    """Unit direction to push food at f: to the line-up point in front of the door,
    then straight through the door, then into the goal. Where robots cannot get
    behind the food for that (it lies against a wall), push it along the wall
    toward the door's axis, or else toward the room's middle."""
    if f[0] > INNER_WALL_X:
        d = np.array([ROOM[2] - 0.3, DOOR_Y]) - f
    elif aligned:
        d = np.array([INNER_WALL_X + 1.5, DOOR_Y]) - f
    else:
        for d in (LINEUP - f, np.array([0.0, DOOR_Y - f[1]]), np.array([4.0, 2.5]) - f):
            d = d / (np.linalg.norm(d) + 1e-9)
            back = f - d * 0.9
            if 0.25 < back[0] < INNER_WALL_X - 0.25 and 0.25 < back[1] < ROOM[3] - 0.25:
                break
    return d / (np.linalg.norm(d) + 1e-9)


def _through_door(pos, want, f):
    """Robots on the other side of the inner wall from the food go via the door."""
    door = np.array([INNER_WALL_X, DOOR_Y])
    other_side = (pos[:, 0] - INNER_WALL_X) * (f[0] - INNER_WALL_X) < 0
    far_from_door = np.abs(pos[:, 1] - DOOR_Y) > DOOR_WIDTH / 2 - 0.25
    away = np.where(pos[:, 0] > INNER_WALL_X, 0.4, -0.4)
    via = np.stack([INNER_WALL_X + away, np.full(len(pos), DOOR_Y)], axis=1)
    cross = np.stack([np.where(pos[:, 0] > INNER_WALL_X, -1.0, 1.0), DOOR_Y - pos[:, 1]], axis=1)
    detour = np.where(far_from_door[:, None], via - pos, cross)
    del door
    return np.where(other_side[:, None], detour, want)


def _steer(want, head):
    """Discrete actions that move each robot along ``want`` (world frame): translate along
    the body axis nearest the wanted direction, or turn until one is near it."""
    speed = np.linalg.norm(want, axis=1)
    err = np.arctan2(want[:, 1], want[:, 0]) - head
    quadrant = np.round(err / (np.pi / 2))
    resid = (err - quadrant * np.pi / 2 + np.pi) % (2 * np.pi) - np.pi
    q = quadrant.astype(int) % 4  # 0 forward, 1 left, 2 backward, 3 right
    move = np.array([FORWARD, LEFT, BACKWARD, RIGHT])[q]
    acts = np.where(np.abs(resid) < math.radians(22), move, np.where(resid > 0, TURN_CCW, TURN_CW))
    return np.where(speed < 1e-6, STAY, acts)
