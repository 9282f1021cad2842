"""The scripted heuristic of ``volleyball``: a policy object with its own memory.

Scripted players with privileged state (the ball's and agents' states, who
touched the ball last). The team on whose side the ball will come down sends
one agent to stand just behind where it comes down and jump at the moment that,
by this policy's model of the contact, returns the ball over the net; see
:meth:`VolleyballHeuristic.actions` for how, and the numbers. Its memory is a
receiver's jump plan and its standing point while the ball flies as predicted.
"""

from __future__ import annotations

import math

import numpy as np

from harness.heuristic import HeuristicPolicy
from tasks.volleyball import (AGENT_FORCE, AGENT_HEIGHT, AGENT_MASS, AGENT_RADIUS, COURT, HOMES, NET_HEIGHT,
                              NET_T, NET_X, _mirror, _wrap)


class VolleyballHeuristic(HeuristicPolicy):
    """Receive the ball on the side it comes down and send it back over the net."""

    def __init__(self, env):
        super().__init__(env)
        c = self.cfg = env.cfg
        self.side, self.team_of, self.jump_speed = env.side, env.team_of, env.jump_speed
        # The contact model: jump moments over one jump's air time, and a time step that
        # keeps the ball's travel per step near 4 cm at Earth's g or any other.
        self._jump_delays = int(math.ceil(2 * self.jump_speed / c.agent_gravity / c.dt)) + 1
        self._tau = 0.004 * math.sqrt(9.81 / c.gravity)

    def reset(self, env):
        self._stand_cache = None        # (receiver, predicted ball position, velocity, stand)
        self._jump_plan = None          # (receiver, env step of its jump; inf: no jump)

    def actions(self, env):
        """Scripted players (privileged state). The team on whose side the ball will come down
        sends its agent nearer that point (and allowed to touch the ball: not the last
        toucher) to stand just behind it, so that the ball strikes the front rim of the
        agent's top and glances toward the net; the agent jumps at the moment that, by the
        policy's own model of the contact (:meth:`_hit_quality`), sends the ball over the net
        with room to spare, into the opponents' half, far from them. Its teammate keeps its
        distance at the home point of the other lane; with the ball bound for the other half
        both wait at their home points, facing the net.

        Against ``random`` it wins 98 of 100 games, sides swapped every game
        (``harness match heuristic random --task volleyball --games 100``, pymunk;
        docs/notes/2026-12-volleyball.md); ``tests/test_volleyball.py::test_heuristic_beats_random`` plays
        10 a side. The points it loses it could not reach in time, or the contact went
        otherwise than its model said."""
        c, w = self.cfg, env.world
        self._step = env.steps          # the env step being planned, for the methods below
        pos, head, vel = w.robot_states()
        z = w.robot_heights()
        bp, bv = w.ball_state()
        target = np.concatenate([HOMES, _mirror(HOMES)])
        jump = np.zeros(4, bool)
        anchor = _descent_point(bp, bv, c.gravity, 1.8)
        anchor_side = 0 if anchor[0] < NET_X else 1
        team = anchor_side
        members = np.flatnonzero(self.team_of == team)
        eligible = [i for i in members.tolist() if i != env.last_toucher]
        if eligible:
            d = np.linalg.norm(pos[eligible] - anchor, axis=1)
            i = eligible[int(np.argmin(d))]
            opponents = pos[self.team_of != team]
            stand, jump_now = self._plan_receiver(i, pos[i], vel[i], z[i], bp, bv, opponents)
            target[i] = stand
            jump[i] = jump_now
            # The teammate keeps its distance: it waits at the home point of the other lane.
            st = stand if self.side[i] > 0 else _mirror(stand)
            cover = HOMES[0] if st[1] > 5.0 else HOMES[1]
            target[i ^ 1] = cover if self.side[i] > 0 else _mirror(cover)
        want_head = np.where(self.side > 0, 0.0, math.pi)
        acts = _steer(target, want_head, pos, vel, head, AGENT_FORCE / AGENT_MASS, c.agent_speed, c.dt)
        acts[:, 3] = jump
        return {a: acts[i].copy() for i, a in enumerate(env.agents)}

    def _plan_receiver(self, i, q, v, z, bp, bv, opponents):
        """Where receiver i should stand and whether it jumps now: (stand (2,), jump)."""
        c = self.cfg
        s = self.side[i]
        if z > 1e-6:
            return q, False            # in the air: hold still, the contact is on its way
        if float(np.linalg.norm(v)) < 0.3:
            # In place: pick the jump moment (or none) that works best from exactly here, and
            # keep to it while it still works (a plan remade each step would drift).
            t_jump = np.concatenate([np.arange(self._jump_delays) * c.dt, [np.inf]])
            qual = self._hit_quality(bp, bv, np.repeat(q[None], len(t_jump), axis=0), t_jump,
                                     s, opponents)
            plan = self._jump_plan
            if plan is not None and plan[0] == i:
                k = plan[1] - self._step if np.isfinite(plan[1]) else len(qual) - 1
                if 0 <= k < len(qual) and qual[k] > _FEASIBLE:
                    return q, k == 0
            best = int(np.argmax(qual))
            if qual[best] > _FEASIBLE:
                self._jump_plan = (i, self._step + best if best < len(qual) - 1 else np.inf)
                return q, best == 0
            # Nothing works from here (the agent stops within ~5 cm of its aim, and the band
            # that works can be narrower): one step's nudge (~10 cm) to where the most does.
            nudges = q + _NUDGE * np.stack([np.cos(_NUDGE_DIRS), np.sin(_NUDGE_DIRS)], axis=1)
            qual = self._hit_quality(bp, bv, np.repeat(nudges, len(t_jump), axis=0),
                                     np.tile(t_jump, len(nudges)), s, opponents)
            qual = qual.reshape(len(nudges), len(t_jump))
            qual[:, :2] = _INFEASIBLE          # the nudge takes a step or two to settle
            count = (qual > _FEASIBLE).sum(axis=1) * self._inside_half(nudges, s)
            if count.max() > 0:
                return nudges[int(np.argmax(count))], False
        # The stand holds while the ball flies as predicted (no touch, no bounce since).
        cached = self._stand_cache
        if (cached is not None and cached[0] == i and np.allclose(cached[1], bp, atol=1e-6)
                and np.allclose(cached[2], bv, atol=1e-6)):
            stand = cached[3]
        else:
            stand = self._choose_stand(i, q, bp, bv, opponents)
        g, dt = c.gravity, c.dt
        nxt_p = bp + bv * dt - np.array([0.0, 0.0, 0.5 * g * dt * dt])
        self._stand_cache = (i, nxt_p, bv - np.array([0.0, 0.0, g * dt]), stand)
        return stand, False

    def _choose_stand(self, i, q, bp, bv, opponents):
        """The standing point, behind where the ball comes down, from which the most jump
        moments send the ball over, also a few centimetres nearer or farther (the agent
        stops within about 5 cm of where it aims); ties: the nearest."""
        c = self.cfg
        s = self.side[i]
        anchor = _descent_point(bp, bv, c.gravity, 1.8)
        r = c.ball_radius
        deltas = AGENT_RADIUS + np.arange(-2, 2 + int(0.5 * r / 0.025)) * 0.025
        phis = np.radians([-40.0, -20.0, 0.0, 20.0, 40.0])
        u = s * np.stack([np.cos(phis), np.sin(phis)], axis=1)           # (P, 2) toward the target
        stands = anchor[None, None, :] - deltas[None, :, None] * u[:, None, :]   # (P, D, 2)
        P, D = stands.shape[:2]
        stands = stands.reshape(-1, 2)
        t_jump = np.concatenate([np.arange(self._jump_delays) * c.dt, [np.inf]])
        qual = self._hit_quality(bp, bv, np.repeat(stands, len(t_jump), axis=0),
                                 np.tile(t_jump, len(stands)), s, opponents)
        qual = qual.reshape(P, D, len(t_jump))
        # The jump must come after the agent stands there.
        arrive = np.linalg.norm(stands - q, axis=1).reshape(P, D) / c.agent_speed + 0.3
        late = t_jump[None, None, :] < arrive[:, :, None]
        late[:, :, -1] = False
        qual = np.where(late, _INFEASIBLE, qual)
        qual = np.concatenate([_window_min(qual[:, :, :-1]), qual[:, :, -1:]], axis=2)
        near = qual.copy()                  # also 2 grid points (5 cm) nearer and farther
        for shift in (1, 2):
            near[:, shift:] = np.minimum(near[:, shift:], qual[:, :-shift])
            near[:, :-shift] = np.minimum(near[:, :-shift], qual[:, shift:])
        count = (near > _FEASIBLE).sum(axis=2).reshape(-1).astype(float)
        inside = self._inside_half(stands, s)
        score = np.where(inside, count - 0.05 * np.linalg.norm(stands - q, axis=1), -np.inf)
        if not np.isfinite(score).any() or score.max() <= 0:
            # Nothing works from anywhere we can reach: get under the ball anyway.
            return np.clip(anchor - s * np.array([AGENT_RADIUS + 0.2 * r, 0.0]), *self._half_box(s))
        return stands[int(np.argmax(score))]

    def _half_box(self, s):
        m = AGENT_RADIUS + 0.02
        if s > 0:
            return np.array([m, m]), np.array([NET_X - NET_T / 2 - m, COURT[3] - m])
        return np.array([NET_X + NET_T / 2 + m, m]), np.array([COURT[2] - m, COURT[3] - m])

    def _inside_half(self, pts, s):
        lo, hi = self._half_box(s)
        return np.all((pts >= lo) & (pts <= hi), axis=1)

    def _hit_quality(self, bp, bv, stands, t_jump, s, opponents):
        """How well each candidate (standing on the floor, still, at ``stands`` (C, 2), jumping
        ``t_jump`` s from now, inf: no jump) returns the ball: > _FEASIBLE when it goes over the net with
        room to spare and lands in the opponents' half; higher farther from the net's line,
        the back line and the opponents. The contact is the task's model of the 2.5D physics
        (a cylinder agent, the ball reflected with restitution relative to the agent); a
        backend resolves contacts on its own steps, so this is an estimate."""
        c = self.cfg
        g, ga, r, J = c.gravity, c.agent_gravity, c.ball_radius, self.jump_speed
        R, H = AGENT_RADIUS, AGENT_HEIGHT
        C = len(stands)
        # Times at which the ball may touch an agent: its centre below the highest top + r.
        t_end = _time_to_height(bp[2], bv[2], g, r)
        # Samples on a grid fixed in episode time, so that plans made on successive steps
        # see the same contacts.
        now = self._step * c.dt
        k0 = math.floor(now / self._tau) + 1
        ts = np.arange(k0, k0 + int(t_end / self._tau) + 2) * self._tau - now
        bz = bp[2] + bv[2] * ts - 0.5 * g * ts * ts
        near = bz < H + c.jump_height + r + 0.05
        ts, bz = ts[near], bz[near]
        if len(ts) == 0:
            return np.full(C, _INFEASIBLE)
        bxy = bp[:2] + bv[:2] * ts[:, None]                               # (S, 2)
        # Agent heights over time (C, S).
        tt = ts[None, :] - t_jump[:, None]
        flying = (tt > 0) & (tt < 2 * J / ga)
        zt = np.where(flying, J * tt - 0.5 * ga * tt * tt, 0.0)
        vzt = np.where(flying, J - ga * tt, 0.0)
        d = bxy[None, :, :] - stands[:, None, :]                           # (C, S, 2)
        rho = np.sqrt((d * d).sum(-1))
        out = np.maximum(rho - R, 0.0)
        dz = bz[None, :] - np.clip(bz[None, :], zt, zt + H)
        dist2 = out * out + dz * dz
        # A backend finds a contact on its own steps, up to a few centimetres deep, and pushes
        # the ball out along the normal there: evaluate both the exact contact and one 40 %
        # of a radius deep, and keep the worse.
        quality = np.full(C, np.inf)
        for depth_frac in (0.0, CONTACT_DEPTH):
            reach = r * (1.0 - depth_frac)
            touching = dist2 < reach * reach
            j = np.argmax(touching, axis=1)
            q = self._after_hit(touching.any(axis=1), j, ts, bxy, bz, bv, d, rho, out, dz, dist2,
                                vzt, stands, t_jump, s, opponents)
            quality = np.minimum(quality, q)
        return quality

    def _after_hit(self, hit, j, ts, bxy, bz, bv, d, rho, out, dz, dist2, vzt, stands, t_jump,
                   s, opponents):
        """The ball's flight after contact at sample j of each candidate, scored."""
        c = self.cfg
        g, ga, e, r, J = c.gravity, c.agent_gravity, c.ball_restitution, c.ball_radius, self.jump_speed
        R, H = AGENT_RADIUS, AGENT_HEIGHT
        C = len(stands)
        rows = np.arange(C)
        dist = np.sqrt(dist2[rows, j]) + 1e-12
        radial = d[rows, j] / (rho[rows, j, None] + 1e-12)
        n = np.concatenate([radial * out[rows, j, None], dz[rows, j, None]], axis=1) / dist[:, None]
        th = ts[j]
        vb = np.concatenate([np.broadcast_to(bv[:2], (C, 2)), (bv[2] - g * th)[:, None]], axis=1)
        vr = np.zeros((C, 3))
        vr[:, 2] = vzt[rows, j]
        rel = vb - vr
        vn = (rel * n).sum(1)
        rel = rel - ((1 + e) * np.minimum(vn, 0.0))[:, None] * n
        vo = rel + vr
        po = np.concatenate([bxy[j], bz[j, None]], axis=1) + (r - dist)[:, None] * n
        # Over the net with room, into the opponents' half.
        t_land = _time_to_height(po[:, 2], vo[:, 2], g, r)
        vx_att = s * vo[:, 0]
        gap = s * (NET_X - po[:, 0])
        t_net = np.where(vx_att > 0.1, gap / np.maximum(vx_att, 0.1), np.inf)
        with np.errstate(invalid="ignore"):
            z_net = po[:, 2] + vo[:, 2] * t_net - 0.5 * g * t_net * t_net
        clears = (t_net < t_land) & (z_net > NET_HEIGHT + r + 0.2)
        land = po[:, :2] + vo[:, :2] * t_land[:, None]
        land[:, 0] = _fold(land[:, 0], COURT[0] + r, COURT[2] - r, e)
        land[:, 1] = _fold(land[:, 1], COURT[1] + r, COURT[3] - r, e)
        depth = s * (land[:, 0] - NET_X)
        depth_q = np.minimum(depth - 1.0, 9.5 - depth)
        # No second touch by the same agent (its jump may catch the ball up again).
        us = np.arange(1, 13) * 0.05
        later = th[:, None] + us[None, :]
        pz = po[:, 2, None] + vo[:, 2, None] * us - 0.5 * g * us * us
        pxy = po[:, None, :2] + vo[:, None, :2] * us[None, :, None]
        tt = later - t_jump[:, None]
        fl = (tt > 0) & (tt < 2 * J / ga)
        zl = np.where(fl, J * tt - 0.5 * ga * tt * tt, 0.0)
        dd = pxy - stands[:, None, :]
        o2 = np.maximum(np.sqrt((dd * dd).sum(-1)) - R, 0.0)
        dz2 = pz - np.clip(pz, zl, zl + H)
        again = ((o2 * o2 + dz2 * dz2) < (r + 0.03) ** 2).any(axis=1)
        ok = hit & clears & (depth_q > 0) & ~again
        opp = np.linalg.norm(land[:, None, :] - opponents[None, :, :], axis=2).min(axis=1)
        with np.errstate(invalid="ignore"):
            q = (0.5 * np.minimum(z_net - NET_HEIGHT - r, 1.0) + np.minimum(depth_q, 3.0) / 3.0
                 + 0.5 * np.minimum(opp, 4.0) / 4.0)
        return np.where(ok, q, _INFEASIBLE)


_INFEASIBLE = -10.0
_FEASIBLE = 0.0
_NUDGE = 0.1                                       # m: one step's move from rest at the default dt
_NUDGE_DIRS = np.radians(np.arange(0, 360, 45))
# A backend finds a contact on its own steps, up to a few centimetres deep (pymunk: up to a
# ball radius per ball step), and pushes the ball out along the normal there. The heuristic
# also scores each hit as found this deep, in ball radii, and keeps the worse; 0.3 won
# the most balls dropped on its own side in a sweep of 0-0.4 during development.
CONTACT_DEPTH = 0.3


def _time_to_height(z, vz, g, h):
    """When a body at height z rising at vz comes down through height h (0 if already below)."""
    disc = np.maximum(vz * vz + 2.0 * g * (z - h), 0.0)
    return np.maximum((vz + np.sqrt(disc)) / g, 0.0)


def _descent_point(bp, bv, g, h):
    """Where (x, y) the ball comes down through height h, walls folded in."""
    t = float(_time_to_height(bp[2], bv[2], g, h))
    x = bp[0] + bv[0] * t
    y = bp[1] + bv[1] * t
    return np.array([float(_fold(np.array([x]), COURT[0], COURT[2], 1.0)[0]),
                     float(_fold(np.array([y]), COURT[1], COURT[3], 1.0)[0])])


def _fold(x, lo, hi, e):
    """Positions past a wall folded back in, shortened by restitution e (one bounce)."""
    x = np.where(x > hi, hi - e * (x - hi), x)
    return np.where(x < lo, lo + e * (lo - x), x)


def _window_min(q):
    """Each value's minimum with its neighbours along the last axis: a plan that also works
    a step early or late."""
    if q.shape[-1] < 2:
        return q
    pad = np.full(q.shape[:-1] + (1,), _INFEASIBLE)
    left = np.concatenate([q[..., :1], q[..., :-1]], axis=-1)
    right = np.concatenate([q[..., 1:], pad], axis=-1)
    return np.minimum(np.minimum(left, q), right)


def _steer(target, want_head, pos, vel, head, accel, vmax, dt):
    """MultiDiscrete actions that take each agent to ``target`` and turn it roughly to
    ``want_head``: per body axis, the command (toward, none, away) for this step after which
    braking would stop the agent nearest the target."""
    cos, sin = np.cos(head), np.sin(head)
    d = target - pos
    delta = np.stack([cos * d[:, 0] + sin * d[:, 1], -sin * d[:, 0] + cos * d[:, 1]], axis=1)
    v = np.stack([cos * vel[:, 0] + sin * vel[:, 1], -sin * vel[:, 0] + cos * vel[:, 1]], axis=1)
    err = []
    for u in (0.0, 1.0, -1.0):
        dv = u * vmax - v
        t_acc = np.minimum(np.abs(dv) / accel, dt)
        v1 = v + np.sign(dv) * accel * t_acc
        travel = v * t_acc + 0.5 * np.sign(dv) * accel * t_acc ** 2 + v1 * (dt - t_acc)
        err.append(np.abs(delta - travel - v1 * np.abs(v1) / (2 * accel)))
    err = np.stack(err)                               # (3 commands, n, 2 axes)
    err[0] -= 0.02                                    # standing still wins near-ties
    choice = np.argmin(err, axis=0)                   # 0 none, 1 +axis, 2 -axis
    acts = np.zeros((len(pos), 4), int)
    acts[:, 0] = choice[:, 0]                         # forward branch: 1 forward, 2 back
    acts[:, 1] = choice[:, 1]                         # side branch: 1 left (+y body), 2 right
    # Only roughly: moves are along the body axes whatever the heading, and a turn step is
    # 0.3 rad at the default dt.
    turn = _wrap(want_head - head)
    acts[:, 2] = np.where(np.abs(turn) > 0.4, np.where(turn > 0, 1, 2), 0)
    return acts
