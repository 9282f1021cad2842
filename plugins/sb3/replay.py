"""A compact replay buffer for stacked camera frames: each frame stored once, one byte a pixel.

SB3's ``DictReplayBuffer`` keeps every observation and next observation whole: at the
thesis's camera (4 stacked RGB frames of 128×128, 196,608 bytes) that is 393 kB a
transition, 39 GB for 100,000. :class:`CompactFrameReplayBuffer` stores, per sub-env,
only the newest frame of each observation, as one byte per pixel (the index of its
colour in a table of the colours seen: the cameras draw from a 10-colour palette), in a
ring of frames that outlives the transitions by the stack's depth, and rebuilds the
stacks when it samples: 16 kB a transition at 128×128, 1.6 GB for 100,000.

It relies on how tasks stack frames (tasks/collective_transport.py): channel-first,
oldest first, 3 channels a frame; a new episode's stack repeats its first frame; each
step drops the oldest frame and appends one. It checks both as it adds (a stack that
breaks them is an error naming the option that turns the buffer off) and raises when a
run shows more than 255 colours. Non-image entries (``sensors``) are kept as SB3 keeps
them. Sampling draws exactly as SB3's buffer does (the same ``np.random`` calls), and the
rebuilt observations are the stored ones bit for bit, so a run gives the same numbers
with either buffer.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import DictReplayBufferSamples

CHANNELS = 3
"""Channels of one frame (RGB)."""
UNSEEN = 255


def image_keys(space: spaces.Space) -> list[str]:
    """The entries of a Dict space this buffer compacts: uint8 channel-first frame stacks."""
    if not isinstance(space, spaces.Dict):
        return []
    return [k for k, s in space.spaces.items()
            if is_image_space(s, check_channels=False) and s.shape[0] % CHANNELS == 0
            and s.shape[0] < s.shape[1]]


class CompactFrameReplayBuffer(DictReplayBuffer):
    """SB3's DictReplayBuffer, with stacked frames stored once each (see the module docstring)."""

    def __init__(self, buffer_size: int, observation_space: spaces.Dict, action_space: spaces.Space,
                 device="auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True):
        self.image_keys = image_keys(observation_space)
        if not self.image_keys:
            raise ValueError(f"CompactFrameReplayBuffer needs a Dict observation with a stack of "
                             f"uint8 channel-first frames, not {observation_space}")
        # SB3 allocates every entry whole; give it the other entries only, then add the frames.
        rest = spaces.Dict({k: s for k, s in observation_space.spaces.items() if k not in self.image_keys})
        super().__init__(buffer_size, rest if len(rest.spaces) else spaces.Dict(
            {"_": spaces.Box(0, 1, (1,), np.uint8)}), action_space, device, n_envs,
            optimize_memory_usage, handle_timeout_termination)
        self.full_space = observation_space
        """The whole observation space (``observation_space`` is SB3's part: the other entries)."""
        self._other_keys = list(rest.spaces)
        self.depth = {k: observation_space[k].shape[0] // CHANNELS for k in self.image_keys}
        self.ring = self.buffer_size + max(self.depth.values()) + 1
        """Frame slots per sub-env: the live transitions' frames, their history and one ahead."""
        self.frames = {k: np.zeros((self.ring, self.n_envs, *observation_space[k].shape[1:]), np.uint8)
                       for k in self.image_keys}
        self.time = np.zeros((self.buffer_size, self.n_envs), np.int64)   # add count of each transition
        self.age = np.zeros((self.buffer_size, self.n_envs), np.int8)     # earlier frames in its episode
        self._terminal: dict[str, dict[tuple[int, int], np.ndarray]] = {k: {} for k in self.image_keys}
        self._prev_next: dict[str, np.ndarray | None] = {k: None for k in self.image_keys}
        self._clock = 0
        self._age_now = np.zeros(self.n_envs, np.int64)
        self._started = False
        self.colours = np.zeros((256, CHANNELS), np.uint8)
        self._n_colours = 0
        self._code = np.full(1 << 24, UNSEEN, np.uint8)   # packed RGB -> colour index

    # -- colours -----------------------------------------------------------------------

    def _encode(self, rgb: np.ndarray) -> np.ndarray:
        """(..., 3, H, W) uint8 frames -> (..., H, W) colour indices."""
        rgb = rgb.astype(np.uint32)
        packed = (rgb[..., 0, :, :] << 16) | (rgb[..., 1, :, :] << 8) | rgb[..., 2, :, :]
        codes = self._code[packed]
        if (codes == UNSEEN).any():
            for colour in np.unique(packed[codes == UNSEEN]).tolist():
                if self._n_colours == UNSEEN:
                    raise ValueError("the camera frames show more than 255 colours; the compact "
                                     "replay buffer cannot hold them (--set dqn.compact_buffer=false)")
                self._code[colour] = self._n_colours
                self.colours[self._n_colours] = (colour >> 16, (colour >> 8) & 255, colour & 255)
                self._n_colours += 1
            codes = self._code[packed]
        return codes

    def _decode(self, codes: np.ndarray) -> np.ndarray:
        """(..., H, W) colour indices -> (..., 3, H, W) frames."""
        return np.moveaxis(self.colours[codes], -1, -3)

    # -- adding ------------------------------------------------------------------------

    def add(self, obs: dict[str, np.ndarray], next_obs: dict[str, np.ndarray], action: np.ndarray,
            reward: np.ndarray, done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        pos, t = self.pos, self._clock
        done = np.asarray(done, bool).reshape(self.n_envs)
        if self._started:
            # A sub-env goes on where its last next observation left off, unless that ended an
            # episode or this observation is another one (a reset of the env, a resumed run):
            # then it starts an episode, and its stack must repeat its first frame.
            fresh = self._age_now == 0
            for k in self.image_keys:
                img = np.asarray(obs[k])
                fresh |= ~(img == self._prev_next[k]).reshape(self.n_envs, -1).all(axis=1)
                depth = self.depth[k]
                if fresh.any() and not (img[fresh, :-CHANNELS] == np.tile(
                        img[fresh, :CHANNELS], (1, depth - 1, 1, 1))).all():
                    raise ValueError(f"observation {k!r}: a new episode's frame stack does not repeat "
                                     "its first frame, which the compact replay buffer needs "
                                     "(--set dqn.compact_buffer=false)")
            cut = fresh & (self._age_now > 0)   # an episode left without its end
            if cut.any():  # its last next frame, stored ahead, is about to be overwritten: keep it
                last = (pos - 1) % self.buffer_size
                for k in self.image_keys:
                    for e in np.flatnonzero(cut).tolist():
                        self._terminal[k][(last, e)] = self.frames[k][t % self.ring, e].copy()
            self._age_now[fresh] = 0
        for k in self.image_keys:
            img, nxt, depth = np.asarray(obs[k]), np.asarray(next_obs[k]), self.depth[k]
            if not self._started:  # the first stacks: their history goes into the slots before
                for back in range(1, depth):
                    self.frames[k][(t - back) % self.ring] = self._encode(
                        img[:, (depth - 1 - back) * CHANNELS:(depth - back) * CHANNELS])
            self._prev_next[k] = nxt.copy()
            if not (nxt[:, :-CHANNELS] == img[:, CHANNELS:]).all():
                raise ValueError(f"observation {k!r}: the next frame stack is not this one shifted by "
                                 "one frame, which the compact replay buffer needs "
                                 "(--set dqn.compact_buffer=false)")
            self.frames[k][t % self.ring] = self._encode(img[:, -CHANNELS:])
            newest = self._encode(nxt[:, -CHANNELS:])
            # A continuing episode's next frame is the next observation's newest one: stored
            # ahead now; a finished episode's goes aside (the next slot gets the reset frame).
            self.frames[k][(t + 1) % self.ring] = newest
            terminal = self._terminal[k]
            for e in range(self.n_envs):
                terminal.pop((pos, e), None)
            for e in np.flatnonzero(done).tolist():
                terminal[(pos, e)] = newest[e].copy()
        if not self._started:
            self._age_now[:] = max(self.depth.values()) - 1
            self._started = True
        self.time[pos] = t
        self.age[pos] = np.minimum(self._age_now, 127)
        self._age_now = np.where(done, 0, self._age_now + 1)
        self._clock += 1
        super().add({k: obs[k] for k in self._other_keys} or {"_": np.zeros((self.n_envs, 1), np.uint8)},
                    {k: next_obs[k] for k in self._other_keys} or {"_": np.zeros((self.n_envs, 1), np.uint8)},
                    action, reward, done, infos)

    # -- sampling ----------------------------------------------------------------------

    def _stacks(self, k: str, batch_inds: np.ndarray, env_indices: np.ndarray):
        """The observation and next-observation stacks of entry ``k`` of the sampled transitions."""
        depth = self.depth[k]
        t = self.time[batch_inds, env_indices]
        age = self.age[batch_inds, env_indices].astype(np.int64)
        back = np.arange(depth - 1, -1, -1)                                   # oldest slot first
        slots = (t[:, None] - np.minimum(back[None, :], age[:, None])) % self.ring
        codes = self.frames[k][slots, env_indices[:, None]]                   # (b, depth, H, W)
        nslots = (t[:, None] + 1 - np.minimum(back[None, :], age[:, None] + 1)) % self.ring
        ncodes = self.frames[k][nslots, env_indices[:, None]]
        terminal = self._terminal[k]
        for j, key in enumerate(zip(batch_inds.tolist(), env_indices.tolist())):
            if key in terminal:
                ncodes[j, :-1] = codes[j, 1:]
                ncodes[j, -1] = terminal[key]
        shape = (len(t), depth * CHANNELS, *codes.shape[2:])
        return self._decode(codes).reshape(shape), self._decode(ncodes).reshape(shape)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> DictReplayBufferSamples:
        # SB3's draw of the sub-env, the same call in the same place: the same samples.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        obs = {k: self.observations[k][batch_inds, env_indices] for k in self._other_keys}
        nxt = {k: self.next_observations[k][batch_inds, env_indices] for k in self._other_keys}
        for k in self.image_keys:
            obs[k], nxt[k] = self._stacks(k, batch_inds, env_indices)
        obs = {k: obs[k] for k in self.full_space.spaces}
        nxt = {k: nxt[k] for k in self.full_space.spaces}
        return DictReplayBufferSamples(
            observations={k: self.to_torch(v) for k, v in self._normalize_obs(obs, env).items()},
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations={k: self.to_torch(v) for k, v in self._normalize_obs(nxt, env).items()},
            dones=self.to_torch(self.dones[batch_inds, env_indices]
                                * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(
                self.rewards[batch_inds, env_indices].reshape(-1, 1), env)),
        )

    def nbytes(self) -> int:
        """Bytes held by the buffer's arrays (frames, other entries, actions, rewards, flags)."""
        arrays = [*self.frames.values(), *self.observations.values(), *self.next_observations.values(),
                  self.actions, self.rewards, self.dones, self.timeouts, self.time, self.age, self._code]
        return int(sum(a.nbytes for a in arrays))
