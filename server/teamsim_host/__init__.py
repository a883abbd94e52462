"""The `teamsim` mission kind: the server runs a team simulation for each active run.

For every active run of a `teamsim` mission a worker process (`python -m teamsim.worker`)
simulates the team; the host plays that run's "rover" on the link: the worker's snapshots go
down the run's downlink as `/teamsim/state` (telemetry: thinnable, newest wins), what happens
(mission phases, commands accepted or refused, restarts) as `/marsyard/events` (never
thinned), and `/teamsim/command` messages that viewers publish reach the worker's stdin after
the uplink delay, checked first.

- `host.TeamsimHost`: started by the app (`server.app`) after the link's hub; follows the
  active teamsim runs (change events on the bus, a slow poll as fallback), one
  `session.TeamRun` each.
- `attach.VirtualRover`: the seam on the link's hub for a run without a rover.
"""
