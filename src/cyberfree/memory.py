"""The memory cap of a run: sizes are checked against it before anything is allocated.

A batch of rollouts costs ``trajectories × (per-trajectory bytes + steps × recorded bytes
per step)`` plus its occupancy histogram; a run over the cap (default 4 GiB, changed by the
``CYBERFREE_MAX_MEMORY`` environment variable or ``cyberfree --max-memory``) is refused
with the size it would need and what to change, instead of swapping the machine to death.
"""

from __future__ import annotations

import math
import os
import re

__all__ = [
    "DEFAULT_MAX_MEMORY",
    "ENV_MAX_MEMORY",
    "MemoryLimitError",
    "check_memory",
    "format_bytes",
    "max_memory",
    "parse_bytes",
    "rollout_bytes",
]

ENV_MAX_MEMORY = "CYBERFREE_MAX_MEMORY"
DEFAULT_MAX_MEMORY = 4 * 2**30

#: bytes kept per trajectory whatever is recorded, for the paper's cell: start (4 floats),
#: final state (4), cost, steps taken, held actuator (:func:`rollout_bytes` scales the
#: states with another cell's dimension)
PER_TRAJECTORY = 8 * 4 + 8 * 4 + 8 + 8 + 4
#: bytes of one recorded state (4 floats) and of one recorded actuator index (int32)
STATE_BYTES, ACTUATOR_BYTES = 8 * 4, 4
HISTOGRAM_CHUNKS = 64  # the kernels' fixed work partition (lanes.N_CHUNKS)

_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "m": 10**6, "mb": 10**6, "g": 10**9,
          "gb": 10**9, "t": 10**12, "tb": 10**12, "kib": 2**10, "mib": 2**20, "gib": 2**30,
          "tib": 2**40}
_SIZE_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([a-zA-Z]*)\s*$")


class MemoryLimitError(ValueError):
    """A run (or a memory cap) that breaks the size rule; the message says what to change."""


def parse_bytes(text: str, what: str = ENV_MAX_MEMORY) -> int:
    """``"4GiB"``, ``"512M"``, ``"2e9"`` → bytes; a one-line error naming ``what`` otherwise."""
    m = _SIZE_RE.match(str(text))
    unit = m[2].lower() if m else ""
    if not m or unit not in _UNITS:
        raise MemoryLimitError(f"{what} must be a size such as 4GiB, 512MiB or 2e9 (bytes); "
                               f"got {text!r}")
    value = float(m[1]) * _UNITS[unit]
    if not math.isfinite(value) or value < 1:
        raise MemoryLimitError(f"{what} must be a positive finite size; got {text!r}")
    return int(value)


def max_memory() -> int:
    """The cap in bytes: ``CYBERFREE_MAX_MEMORY`` if set, else 4 GiB."""
    text = os.environ.get(ENV_MAX_MEMORY, "").strip()
    return parse_bytes(text) if text else DEFAULT_MAX_MEMORY


def format_bytes(n: float) -> str:
    """Bytes in binary units, e.g. ``"3.7 GiB"``."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{int(n)} B"


def rollout_bytes(n: int, steps: int, *, record: bool,
                  histogram: tuple[int, int] | None = None, dim: int = 4) -> int:
    """Memory of one batch of ``n`` rollouts of ``steps`` steps of a ``dim``-coordinate
    state (4: the paper's cell), in exact Python integers."""
    state = 8 * int(dim)  # one float64 state
    total = int(n) * (PER_TRAJECTORY - 2 * STATE_BYTES + 2 * state)
    if record:
        total += int(n) * ((int(steps) + 1) * state + int(steps) * ACTUATOR_BYTES)
    if histogram is not None:
        total += HISTOGRAM_CHUNKS * int(histogram[0]) * int(histogram[1]) * 8
    return total


def check_memory(nbytes: int, what: str, change: str) -> None:
    """Refuse ``what`` if it needs more than the cap; ``change`` says which sizes to lower."""
    cap = max_memory()
    if nbytes > cap:
        raise MemoryLimitError(
            f"{what} needs {format_bytes(nbytes)}, over the memory cap of {format_bytes(cap)}; "
            f"lower {change}, or raise the cap with {ENV_MAX_MEMORY}=SIZE "
            "(or cyberfree --max-memory SIZE)")
