"""The cloud: pictures uploaded by the base are cut into blocks and processed in parallel
into the 3D map (sections 2.5 and 3.3: 50 MB blocks, about 300 s per block per instance)."""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

from teamsim.config import Cloud


@dataclass
class CloudState:
    params: Cloud
    uploaded_mb: float = 0.0
    blocked_mb: float = 0.0  # cut into blocks so far
    processed_mb: float = 0.0
    queue: list[float] = field(default_factory=list)  # block sizes waiting [MB]
    running: list[tuple[float, float]] = field(default_factory=list)  # (done at [s], MB)
    first_upload_s: float | None = None

    def upload(self, base_mb: float, dt: float, now: float) -> float:
        """Move up to a tick's worth of pictures from the base; returns MB moved."""
        moved = min(base_mb, self.params.uplink_mbps / 8.0 * dt)
        if moved > 0 and self.first_upload_s is None:
            self.first_upload_s = now
        self.uploaded_mb += moved
        return moved

    def step(self, now: float, final: bool) -> None:
        """Cut full blocks (and the last partial one once ``final``), run what fits."""
        size = self.params.block_mb
        while self.uploaded_mb - self.blocked_mb >= size:
            self.queue.append(size)
            self.blocked_mb += size
        rest = self.uploaded_mb - self.blocked_mb
        if final and rest > 1e-9:
            self.queue.append(rest)
            self.blocked_mb += rest
        while self.running and self.running[0][0] <= now:
            _, mb = heapq.heappop(self.running)
            self.processed_mb += mb
        while self.queue and len(self.running) < self.params.instances:
            mb = self.queue.pop(0)
            duration = self.params.block_process_s * mb / size
            heapq.heappush(self.running, (now + duration, mb))

    def idle(self) -> bool:
        return not self.queue and not self.running
