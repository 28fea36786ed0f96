"""Gymnasium environments of pmarm's arms (docs/envs.md; ``pip install -e '.[envs]'``).

Importing this module registers the ids with Gymnasium:

* ``pmarm/Track-v0``: :class:`~.track.TrackEnv`, follow a scenario's reference; its vector
  entry point :class:`~.vector.TrackVectorEnv` (``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")``).

``gymnasium.make("pmarm/Track-v0", scenario="realistic")`` after ``import pmarm.envs``, or
``gymnasium.make("pmarm.envs:pmarm/Track-v0")`` without it (Gymnasium imports the module).
``import pmarm`` registers them too when Gymnasium is already imported.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .track import TrackEnv
from .vector import TrackVectorEnv

__all__ = ["TrackEnv", "TrackVectorEnv", "IDS", "register_envs"]

#: the registered ids
IDS = ("pmarm/Track-v0",)


def register_envs() -> None:
    """Register :data:`IDS` with Gymnasium (once)."""
    if "pmarm/Track-v0" not in registry:
        register(id="pmarm/Track-v0", entry_point="pmarm.envs.track:TrackEnv",
                 vector_entry_point="pmarm.envs.vector:TrackVectorEnv")


register_envs()
