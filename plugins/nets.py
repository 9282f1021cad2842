"""The camera network of SPEC 3.3.4, shared by the ``dne`` and ``dqn`` plugins.

Thesis (3.3.4): 4 convolutional layers, kernel 4×4, stride 2, 64 channels, tanh;
the flattened output is concatenated with the sensor values and fed to 2 fully
connected layers with ReLU; the outputs are Q-values per action (DQN) or
action scores (DNE).

What lives here:

- :class:`ObservationEncoder` — everything before the fully connected layers.
  For a ``spaces.Dict`` each 3-D ``uint8`` Box (``"image"``: stacked frames,
  channel-first) goes through its own conv stack, scaled to [0, 1] first; every
  other Box (``"sensors"``) is flattened; all are concatenated in the space's
  key order. For a plain Box observation (key_to_door's 64 values) it is just
  a flatten, so :class:`CameraNet` becomes an MLP.
- :class:`CameraNet` — encoder + ``hidden → ReLU → hidden → ReLU → n_actions``
  (DNE's network; its weights are what the genetic algorithm mutates).
- :class:`CameraFeatures` — the encoder as an SB3 ``BaseFeaturesExtractor``;
  DQN puts SB3's ``net_arch=[hidden, hidden]`` ReLU head on it, which is the same
  architecture as :class:`CameraNet`.
- :func:`batch_observations` — per-agent observations stacked into one batch
  of tensors (one forward pass for all robots).
- :data:`ACTIVATIONS` — the hidden layers' activations by option name (``ppo.activation``,
  both of PPO's implementations).

Padding 1 makes each conv layer halve an even side: 32 → 16 → 8 → 4 → 2 (the
default camera; 256 conv features) and 128 → … → 8 (the thesis's camera; 4,096
features). Images must be at least 16 pixels a side. Nothing here knows about
a particular task or algorithm.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "swish": torch.nn.SiLU}

CONV_LAYERS = 4
KERNEL, STRIDE, PADDING = 4, 2, 1


def _is_image(space: spaces.Space) -> bool:
    return isinstance(space, spaces.Box) and len(space.shape) == 3 and space.dtype == np.uint8


def _parts(observation_space: spaces.Space) -> list[tuple[str | None, spaces.Box]]:
    """(key, Box) of each input; the key is None for a plain Box observation."""
    if isinstance(observation_space, spaces.Box):
        return [(None, observation_space)]
    if isinstance(observation_space, spaces.Dict):
        parts = list(observation_space.spaces.items())
        bad = [k for k, s in parts if not isinstance(s, spaces.Box)]
        if not bad:
            return parts
        raise ValueError(f"the camera network takes Box entries only; {bad} are not: {observation_space}")
    raise ValueError(f"the camera network takes a Box or a Dict of Boxes, not {observation_space}")


def camera_refusal(algorithm: str, task_cls, task_config) -> str | None:
    """Why the conv stack cannot take the camera that ``task_config`` asks for, or None.

    For ``Algorithm.supports``: a task with a camera declares ``camera_width`` and
    ``camera_height`` options; each conv layer halves a side, so a side needs
    ``2 ** CONV_LAYERS`` pixels at least.
    """
    sides = [getattr(task_config, k, None) for k in ("camera_width", "camera_height")]
    if None in sides or min(sides) >= 2 ** CONV_LAYERS:
        return None
    return (f"algorithm {algorithm!r} puts {CONV_LAYERS} stride-2 conv layers on the camera, "
            f"which needs at least {2 ** CONV_LAYERS} pixels a side, but task "
            f"{task_cls.name!r} is set to a {sides[0]}x{sides[1]} camera "
            f"(task.camera_width, task.camera_height)")


def conv_stack(in_channels: int, channels: int = 64) -> nn.Sequential:
    """The thesis's 4 conv layers: kernel 4, stride 2, ``channels`` each, tanh."""
    layers: list[nn.Module] = []
    for i in range(CONV_LAYERS):
        layers += [nn.Conv2d(in_channels if i == 0 else channels, channels, KERNEL, STRIDE, PADDING), nn.Tanh()]
    return nn.Sequential(*layers, nn.Flatten())


class ObservationEncoder(nn.Module):
    """Conv stacks for the images, flatten for the rest, concatenated; ``out_dim`` features."""

    def __init__(self, observation_space: spaces.Space, conv_channels: int = 64):
        super().__init__()
        self.keys: list[str | None] = []
        self.image_keys: set[str | None] = set()
        self.convs = nn.ModuleDict()
        self.out_dim = 0
        for key, space in _parts(observation_space):
            self.keys.append(key)
            if _is_image(space):
                c, h, w = space.shape
                if min(h, w) < 2 ** CONV_LAYERS:
                    raise ValueError(f"image {key!r} of shape {space.shape} is too small for "
                                     f"{CONV_LAYERS} stride-2 conv layers: at least {2 ** CONV_LAYERS} "
                                     "pixels a side (channel-first: channels, height, width)")
                self.image_keys.add(key)
                self.convs[str(key)] = conv = conv_stack(c, conv_channels)
                with torch.no_grad():
                    self.out_dim += conv(torch.zeros(1, *space.shape)).shape[1]
            else:
                self.out_dim += int(np.prod(space.shape))

    compute_dtype: torch.dtype = torch.float32
    """The dtype inputs are cast to after scaling: the parameters' (a bfloat16 copy of a
    network, ``plugins.dne.bfloat16_copy``, sets it)."""

    def forward(self, obs: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
        features = []
        dtype = self.compute_dtype
        for key in self.keys:
            x = obs if key is None else obs[key]
            if key in self.image_keys:
                features.append(self.convs[str(key)]((x.float() / 255.0).to(dtype)))
            else:
                features.append(x.float().flatten(1).to(dtype))   # .to(float32): the same tensor
        return features[0] if len(features) == 1 else torch.cat(features, dim=1)


def fully_connected(in_dim: int, hidden_units: int, n_out: int) -> nn.Sequential:
    """The thesis's 2 fully connected ReLU layers and the output layer."""
    return nn.Sequential(nn.Linear(in_dim, hidden_units), nn.ReLU(),
                         nn.Linear(hidden_units, hidden_units), nn.ReLU(),
                         nn.Linear(hidden_units, n_out))


class CameraNet(nn.Module):
    """SPEC 3.3.4's network: observation → one score per action."""

    def __init__(self, observation_space: spaces.Space, n_actions: int, hidden_units: int = 256,
                 conv_channels: int = 64):
        super().__init__()
        self.encoder = ObservationEncoder(observation_space, conv_channels)
        self.head = fully_connected(self.encoder.out_dim, hidden_units, n_actions)

    def forward(self, obs: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
        return self.head(self.encoder(obs))


class CameraFeatures(BaseFeaturesExtractor):
    """:class:`ObservationEncoder` for SB3 policies (``features_extractor_class``).

    Use it with ``normalize_images=False``: the encoder scales images itself, as
    DNE's network does, so both algorithms see the same inputs.
    """

    def __init__(self, observation_space: spaces.Space, conv_channels: int = 64):
        encoder = ObservationEncoder(observation_space, conv_channels)
        super().__init__(observation_space, encoder.out_dim)
        self.encoder = encoder

    def forward(self, observations) -> torch.Tensor:
        return self.encoder(observations)


def batch_observations(observations: dict[str, object], agents: Sequence[str],
                       observation_space: spaces.Space) -> torch.Tensor | dict[str, torch.Tensor]:
    """The observations of ``agents`` stacked along a first batch axis, as tensors.

    Images stay ``uint8`` (the network scales them); a Dict becomes a dict of tensors.
    """
    if isinstance(observation_space, spaces.Dict):
        return {key: torch.from_numpy(np.stack([np.asarray(observations[a][key]) for a in agents]))
                for key in observation_space.spaces}
    return torch.from_numpy(np.stack([np.asarray(observations[a], dtype=np.float32) for a in agents]))
