"""What a checkpoint holds besides the weights, so that a resumed run is the run it would have been.

A run resumes at an *update boundary* (PPO: a rollout trained on; DQN: between two
gradient updates; the algorithms say where theirs are). There it needs, besides the
networks and optimisers, every random state the continuation draws from and the
environment copies' bookkeeping. This module captures and restores them, as JSON so
they travel inside a checkpoint's ``state.json``:

- :func:`rng_states` / :func:`set_rng_states`: torch's generator (and CUDA's), numpy's
  global one, Python's ``random``;
- :func:`generator_state` / :func:`set_generator_state`: a ``numpy.random.Generator``;
- :func:`dumps` / :func:`loads`: a pickle of live objects (environment copies mid-episode,
  see :meth:`plugins.sb3.vec.SharedPolicyVecEnv.copies_state`) in which named *external*
  objects (a self-play schedule, frozen sub-controllers) are referred to, not copied, and
  are the continuing run's own on the way back; :func:`encode` / :func:`decode` carry the
  bytes in JSON;
- :func:`sign` / :func:`check_signed`: a digest of a checkpoint's JSON state and of the
  files it names, so a flipped or truncated file fails when the checkpoint is loaded,
  not halfway through the training that follows (``torch.load`` does not check its
  archive's CRCs).

Nothing here knows an algorithm; ``plugins/sb3/base.py`` and ``plugins/lean_ppo.py`` use it.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import pickle
import random
from typing import Any

import numpy as np
import torch

# The runner's record of a complete checkpoint, and its file digest: one of each.
from harness.run.results import MANIFEST
from harness.run.results import _sha256 as file_digest

SIGNATURE = "sha256"
"""Key of a signed state: the digests of the state itself and of the files it names."""


# -- random states ---------------------------------------------------------------------

def encode(raw: bytes) -> str:
    return base64.b64encode(raw).decode("ascii")


def decode(text: str) -> bytes:
    return base64.b64decode(text.encode("ascii"), validate=True)


def rng_states(device: torch.device | str | None = None) -> dict[str, Any]:
    """The global generators' states as JSON: torch's (and CUDA's when ``device`` is a
    CUDA device), numpy's legacy global one, Python's ``random``. Takes nothing from them."""
    legacy = np.random.get_state(legacy=False)
    version, words, gauss = random.getstate()
    states = {"torch": encode(torch.get_rng_state().numpy().tobytes()),
              "numpy": {**legacy, "state": {"key": legacy["state"]["key"].tolist(),
                                            "pos": int(legacy["state"]["pos"])}},
              "python": [version, list(words), gauss]}
    if device is not None and torch.device(device).type == "cuda" and torch.cuda.is_initialized():
        states["cuda"] = [encode(s.numpy().tobytes()) for s in torch.cuda.get_rng_state_all()]
    return states


def set_rng_states(states: dict[str, Any]) -> None:
    """Restore what :func:`rng_states` returned."""
    torch.set_rng_state(torch.frombuffer(bytearray(decode(states["torch"])), dtype=torch.uint8))
    legacy = dict(states["numpy"])
    legacy["state"] = {"key": np.array(legacy["state"]["key"], dtype=np.uint32),
                       "pos": legacy["state"]["pos"]}
    np.random.set_state(legacy)
    version, words, gauss = states["python"]
    random.setstate((version, tuple(words), gauss))
    if "cuda" in states and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([torch.frombuffer(bytearray(decode(s)), dtype=torch.uint8)
                                      for s in states["cuda"]])


def generator_state(generator: np.random.Generator) -> dict:
    return generator.bit_generator.state  # already plain JSON (big ints included)


def set_generator_state(generator: np.random.Generator, state: dict) -> None:
    generator.bit_generator.state = state


# -- live objects, with the continuing run's own externals -----------------------------

class _Pickler(pickle.Pickler):
    def __init__(self, file, externals: dict[str, Any]):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._names = {id(obj): name for name, obj in externals.items()}

    def persistent_id(self, obj):
        return self._names.get(id(obj))


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, externals: dict[str, Any]):
        super().__init__(file)
        self._externals = externals

    def persistent_load(self, pid):
        if pid not in self._externals:
            raise pickle.UnpicklingError(f"the saved copies refer to {pid!r}, which this run "
                                         f"does not have (it has {sorted(self._externals)})")
        return self._externals[pid]


def dumps(obj: Any, externals: dict[str, Any] | None = None) -> bytes:
    """Pickle ``obj``; the objects of ``externals`` (name -> object) are saved by name."""
    buffer = io.BytesIO()
    _Pickler(buffer, externals or {}).dump(obj)
    return buffer.getvalue()


def loads(blob: bytes, externals: dict[str, Any] | None = None) -> Any:
    """Unpickle what :func:`dumps` wrote; names resolve to this run's ``externals``."""
    return _Unpickler(io.BytesIO(blob), externals or {}).load()


# -- checked files ---------------------------------------------------------------------



def drop_manifest(path: str) -> None:
    """Before writing into a checkpoint directory that has a manifest (the one a resumed
    run loaded): it describes the files about to be replaced, and a stale one would make
    the runner reject this checkpoint as damaged."""
    try:
        os.remove(os.path.join(path, MANIFEST))
    except FileNotFoundError:
        pass


def _state_digest(state: dict) -> str:
    rest = {k: v for k, v in state.items() if k != SIGNATURE}
    return hashlib.sha256(json.dumps(rest, sort_keys=True).encode()).hexdigest()


def sign(state: dict, directory: str, files: list[str]) -> dict:
    """``state`` with :data:`SIGNATURE`: the digest of its own entries and of each of
    ``files`` in ``directory`` (written before the state is)."""
    signed = {k: v for k, v in state.items() if k != SIGNATURE}
    signed[SIGNATURE] = {"state": _state_digest(signed),
                         "files": {name: file_digest(os.path.join(directory, name)) for name in files}}
    return signed


def check_signed(state: dict, directory: str, what: str, may_lack=()) -> None:
    """Raise ValueError, naming the part, when a signed ``state`` or a file it names does
    not match its digest; an unsigned state (from before signatures) passes. A file named in
    ``may_lack`` may be missing (an archive left it out); when present it is checked."""
    signature = state.get(SIGNATURE)
    if signature is None:
        return
    if _state_digest(state) != signature.get("state"):
        raise ValueError(f"{what} does not match its own sha256: it was changed after it was written")
    for name, digest in signature.get("files", {}).items():
        path = os.path.join(directory, name)
        if not os.path.isfile(path):
            if name in may_lack:
                continue
            raise FileNotFoundError(f"{what} names {name}, which is missing")
        if file_digest(path) != digest:
            raise ValueError(f"{name} does not match the sha256 that {what} recorded for it "
                             "(damaged or cut short)")
