"""The progress of a run over time, kept by the host so that a viewer who connects late still
sees the whole of each plot (figures 2.8 to 2.10 of the dissertation, as they grow).

Each snapshot adds one point; past `2 * max_points` points every other one is dropped, so the
series stay bounded and evenly thinned over the whole mission.
"""

from __future__ import annotations

from typing import Any

CHANNELS = ("hf", "uhf", "optical")


class ProgressHistory:
    """Series by simulated time [s]: per agent the fraction of the floor it knows
    (`occupancy_known`) and has imaged (`imaged`), the team's imaged fraction, megabytes at the
    base and processed by the cloud, and per channel the number of links and their best rate."""

    def __init__(self, max_points: int = 150) -> None:
        self.max_points = max_points
        self.clear()

    def clear(self) -> None:
        self.t: list[float] = []
        self.agents: dict[str, dict[str, list[float]]] = {}
        self.team: dict[str, list[float]] = {
            "imaged_truth": [],
            "base_received_mb": [],
            "cloud_processed_mb": [],
        }
        self.links: dict[str, dict[str, list[float]]] = {
            ch: {"edges": [], "best_rate_bps": []} for ch in CHANNELS
        }

    def add(self, snapshot: dict[str, Any]) -> None:
        time_s = float(snapshot.get("time_s", 0.0))
        if self.t and time_s <= self.t[-1]:
            if time_s < self.t[-1]:  # a restarted simulation starts again from zero
                self.clear()
            else:
                return
        self.t.append(time_s)
        n = len(self.t)
        for agent in snapshot.get("agents", []):
            series = self.agents.setdefault(
                str(agent.get("name")),
                {"occupancy_known": [0.0] * (n - 1), "imaged": [0.0] * (n - 1)},
            )
            for key in ("occupancy_known", "imaged"):
                series[key].append(round(float(agent.get(key, 0.0)), 4))
        progress = snapshot.get("progress", {})
        for key, values in self.team.items():
            values.append(round(float(progress.get(key, 0.0)), 4))
        links = snapshot.get("links", {})
        for ch, series in self.links.items():
            edges = links.get(ch, [])
            series["edges"].append(float(len(edges)))
            series["best_rate_bps"].append(
                max((e.get("rate_bps", 0.0) for e in edges), default=0.0)
            )
        if n > 2 * self.max_points:
            self._halve()

    def _halve(self) -> None:
        """Keep every other point, and always the newest."""

        def thin(values: list[float]) -> list[float]:
            kept = values[-1::-2][::-1]
            return kept

        self.t = thin(self.t)
        for series in self.agents.values():
            for key in series:
                series[key] = thin(series[key])
        for key in self.team:
            self.team[key] = thin(self.team[key])
        for series in self.links.values():
            for key in series:
                series[key] = thin(series[key])

    def to_json(self) -> dict[str, Any]:
        return {"t": self.t, "agents": self.agents, "team": self.team, "links": self.links}
