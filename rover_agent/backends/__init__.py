"""Drive backends by name: `sim`, `none`, and `serial:PORT` (the Arduino firmware)."""

from __future__ import annotations

from rover_agent.backends.base import (
    BackendContext,
    BackendError,
    BackendFactory,
    DriveBackend,
    DriveReading,
)
from rover_agent.backends.none import make_none
from rover_agent.backends.sim import make_sim

BACKENDS: dict[str, BackendFactory] = {"sim": make_sim, "none": make_none}


def make_backend(spec: str, context: BackendContext) -> DriveBackend:
    """The backend named by `spec` ("sim", "none", "serial:/dev/ttyACM0")."""
    name, _, arg = spec.partition(":")
    factory = BACKENDS.get(name)
    if factory is None:
        known = ", ".join(sorted(BACKENDS))
        raise BackendError(f"unknown backend {spec!r}; the backends are: {known}")
    return factory(arg, context)


__all__ = [
    "BACKENDS",
    "BackendContext",
    "BackendError",
    "DriveBackend",
    "DriveReading",
    "make_backend",
]
