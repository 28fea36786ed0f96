"""Gymnasium environments of pmarm's arms (docs/envs.md; ``pip install -e '.[envs]'``).

Importing this module registers the ids with Gymnasium:

* ``pmarm/Track-v0``: :class:`~.track.TrackEnv`, follow a scenario's reference; its vector
  entry point :class:`~.vector.TrackVectorEnv` (``gymnasium.make_vec(...,
  vectorization_mode="vector_entry_point")``);
* ``pmarm/Reach-v0``: :class:`~.reach.ReachEnv`, bring the tip to a target drawn per episode
  and hold it; its vector entry point :class:`~.vector.ReachVectorEnv`.

``gymnasium.make("pmarm/Track-v0", scenario="realistic")`` after ``import pmarm.envs``, or
``gymnasium.make("pmarm.envs:pmarm/Track-v0")`` without it (Gymnasium imports the module).
``import pmarm`` registers them too when Gymnasium is already imported.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .reach import ReachEnv
from .track import TrackEnv
from .vector import ArmVectorEnv, ReachVectorEnv, TrackVectorEnv

__all__ = ["TrackEnv", "ReachEnv", "ArmVectorEnv", "TrackVectorEnv", "ReachVectorEnv", "IDS",
           "register_envs"]

#: the registered ids, with their environment and vector entry point
_ENTRIES = {"pmarm/Track-v0": ("pmarm.envs.track:TrackEnv", "pmarm.envs.vector:TrackVectorEnv"),
            "pmarm/Reach-v0": ("pmarm.envs.reach:ReachEnv", "pmarm.envs.vector:ReachVectorEnv")}
IDS = tuple(_ENTRIES)


def register_envs() -> None:
    """Register :data:`IDS` with Gymnasium (once)."""
    for env_id, (entry, vector) in _ENTRIES.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry, vector_entry_point=vector)


register_envs()
