"""The `teamsim` mission kind: the server runs a team simulation for each active run.

For every active run of a `teamsim` mission a worker process (`python -m teamsim.worker`)
simulates the team; the host plays that run's "rover" on the link: the worker's snapshots go
down the run's downlink as `/teamsim/state` (telemetry: thinnable, newest wins), what happens
(mission phases, commands accepted or refused, restarts) as `/marsyard/events` (never
thinned), and `/teamsim/command` messages that viewers publish reach the worker's stdin after
the uplink delay, checked first.

- `install.install_teamsim_host(app)`: wires it into an app (after the link).
- `host.TeamsimHost`: follows the active teamsim runs, one `session.TeamRun` each.
- `attach.VirtualRover`: the seam on the link's hub for a run without a rover.
"""
