"""Controller protocol and the iteration memory (the learned parameter trajectory).

A controller has no hidden state. Per trial::

    state = controller.start(memory, n_samples, dt)        # memory: what earlier trials learned
    u, state = controller.step(k, t, x1, x2, ref, state)   # at every control sample k
    controller.ended(state, status)                         # optional: how the trial ended
    memory = controller.finish(memory, state)               # the memory for the next trial

``x1, x2`` are the measured positions and velocities (the plant's ``state()``); ``ref`` is a
:class:`RefSample` (reconstructed reference and the bound); ``status`` is the trial's status
(``"ok"`` or why it ended early), for a controller that learns only from complete trials. The
memory is a :class:`Memory` (named arrays) that can be saved and loaded, so a trial replays
exactly from (memory, seed).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol

import numpy as np

from .._io import write_npz

__all__ = ["RefSample", "Memory", "Controller", "memory_owner", "stored_trajectory"]


class RefSample(NamedTuple):
    """Reference at one control sample: ``x_g, x_g', x_g''`` (n,) and ``psi, psi'``; and, for
    controllers of one's own (the trial loop fills them, ``None`` where there is nothing):
    ``xc, xcd`` the desired trajectory before reconstruction and its derivative (n,), ``xr``
    the impedance loop's desired ``x_r`` (m, Eq. (49)), ``force`` the measured tip force (N,
    on a plant with a contact surface)."""

    xg: np.ndarray
    xgd: np.ndarray
    xgdd: np.ndarray
    psi: float
    psid: float
    xc: np.ndarray | None = None
    xcd: np.ndarray | None = None
    xr: float | None = None
    force: float | None = None


@dataclass
class Memory:
    """Iteration memory: named arrays carried from trial to trial (``trials`` done so far).

    ``info`` describes the update that produced this memory from the last trial (e.g. the
    learning step and the stiffness estimate of ``ilbc_practical``): named arrays or strings
    that the trial loop records per trial in the results. It is not part of the state: a
    memory saved and loaded without it learns identically.
    """

    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    trials: int = 0
    info: dict[str, Any] = field(default_factory=dict)
    #: who wrote it: the controller and the channel layout (``""``: nobody yet, or an old file)
    owner: str = ""

    def copy(self) -> Memory:
        """A copy of the state (``info`` belongs to the update that made this memory: not
        copied)."""
        return Memory({k: v.copy() for k, v in self.arrays.items()}, self.trials,
                      owner=self.owner)

    def check_owner(self, owner: str) -> None:
        """Refuse a memory that another controller or channel layout wrote (their arrays may
        share names: ``ilbc`` and ``iilsmc`` both keep ``zeta`` and ``dhat``)."""
        if self.owner and self.owner != owner:
            raise ValueError(f"memory was written by {self.owner}; this run is {owner}: a "
                             f"memory loads only into the controller and channels that wrote it")

    def save(self, path) -> None:
        """Save to ``.npz`` (atomic)."""
        write_npz(path, __trials__=np.array(self.trials), __owner__=np.array(self.owner),
                  **self.arrays)

    @classmethod
    def load(cls, path) -> Memory:
        """Load a memory written by :meth:`save`."""
        try:
            z = np.load(path)
        except (OSError, ValueError) as exc:
            raise ValueError(f"memory file {str(path)!r} cannot be read: {exc}") from None
        with z:
            arrays = {k: z[k].copy() for k in z.files if k not in ("__trials__", "__owner__")}
            owner = str(z["__owner__"]) if "__owner__" in z.files else ""
            return cls(arrays, int(z["__trials__"]), owner=owner)


def stored_trajectory(memory: Memory, name: str, n_samples: int, n: int) -> np.ndarray:
    """The memory's ``(n_samples, n)`` trajectory ``name`` (zeros when it holds none, the first
    trial); one of another shape is refused (a memory of another ``T``, ``dt`` or arm)."""
    value = memory.arrays.get(name)
    if value is None:
        return np.zeros((n_samples, n))
    if value.shape != (n_samples, n):
        raise ValueError(f"memory {name} has shape {value.shape}, this trial needs "
                         f"{(n_samples, n)} (same T, dt and channels)")
    return value


def memory_owner(controller, n: int, n_base: int) -> str:
    """The ``Memory.owner`` of a controller's memory on ``n`` channels, ``n_base`` of them base
    joints."""
    name = getattr(controller, "name", type(controller).__name__)
    return f"controller {name!r} on {n} channels ({n_base} base joints)"


class Controller(Protocol):
    """See the module docstring."""

    name: str
    uses_barrier: bool  # True when the law is undefined once ||s1|| >= psi

    def start(self, memory: Memory, n_samples: int, dt: float) -> Any: ...

    def step(self, k: int, t: float, x1: np.ndarray, x2: np.ndarray, ref: RefSample,
             state: Any) -> tuple[np.ndarray, Any]: ...

    def finish(self, memory: Memory, state: Any) -> Memory: ...
