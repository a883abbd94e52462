"""Each shipped template completed by a scripted student, and failed by a wrong script.

The student's scripts run through the preview's kinematics in the real `mini` yard (see
scripted.py); the record they leave is checked by the server's checker as a stored run's
would be. (The networked end to end lives in test_runs.py.)
"""

from __future__ import annotations

import pytest

from server.objectives.checker import Status, check_run
from server.objectives.language import parse_objectives
from server.objectives.record import RoverEvent, RunRecord, Uplink
from server.objectives.templates import BY_SLUG, TEMPLATES
from server.objectives.yardmap import yard_map
from tests.server.objectives.scripted import drive, yard_document

T0 = 1_800_000_000.0

# slug: (the scripts of a good student, of a wrong one); each script sent 5 s after the last
# one's moves end
SCRIPTS: dict[str, tuple[list[str], list[str]]] = {
    "first-look": (["capture south-west"], ["forward 0.5"]),
    "drive-to-landmark": (["goto 5.0 1.4\nwait 3"], ["goto 3 1.4\nwait 3"]),
    "drive-back-5s": (["goto 4 0.8", "goto 1 1"], ["goto 4 0.8"]),
    "square-by-script": (
        ["repeat 4 {\n  forward 1\n  turn 90\n}"],
        ["repeat 4 {\n  forward 1\n  turn -90\n}"],
    ),
    "find-the-ball": (
        ["goto 4.5 2\ngoto 4.5 6\nface 90\ncapture"],
        ["goto 4.5 2\nface 0\ncapture"],
    ),
    "moon-slalom": (
        ["goto 2.2 3\ngoto 3.8 3.3\ngoto 3.8 4\ngoto 3.8 4.7\ngoto 2.2 5"],
        ["goto 2.2 3\ngoto 3.8 4\ngoto 2.2 5"],
    ),
    "windowed": (["goto 4.5 2\ngoto 4.7 6.7"], ["goto 4.5 2\ngoto 4.7 5"]),
    "mars-closest": (["goto 1.5 5\ngoto 3 6.5"], ["goto 1.5 5", "goto 3 6.5"]),
    "localize-then-go": (["scan\ngoto 4.5 2.5\nwait 2"], ["scan\ngoto 4.5 1.5\nwait 2"]),
}


def run_scripts(scripts: list[str]) -> RunRecord:
    yard = yard_document("mini")
    record = RunRecord(1, T0, None, simulated=True)
    at, pose = T0 + 5.0, None
    for text in scripts:
        pose = drive(record, text, yard, at=at, start=pose)
        at = max(entry.t for entry in record.entries()) + 5.0
    record.ended = at
    return record


def verdicts_of(slug: str, record: RunRecord) -> list[Status]:
    template = BY_SLUG[slug]
    yard = yard_map(yard_document(template.yard))
    return [v.status for v in check_run(parse_objectives(template.objectives), yard, record)]


def test_every_template_has_a_scripted_student() -> None:
    assert set(SCRIPTS) | {"team-mapping"} == {t.slug for t in TEMPLATES}
    assert len(TEMPLATES) == 10


@pytest.mark.parametrize("slug", sorted(SCRIPTS))
def test_a_good_student_meets_every_objective(slug: str) -> None:
    statuses = verdicts_of(slug, run_scripts(SCRIPTS[slug][0]))
    assert statuses == [Status.met] * len(statuses)


@pytest.mark.parametrize("slug", sorted(SCRIPTS))
def test_a_wrong_script_fails_an_objective(slug: str) -> None:
    statuses = verdicts_of(slug, run_scripts(SCRIPTS[slug][1]))
    assert Status.failed in statuses and Status.pending not in statuses


def team_record(milestone: bool, commands: int) -> RunRecord:
    record = RunRecord(1, T0, T0 + 600, simulated=True)
    for n in range(commands):
        record.uplinks.append(Uplink(T0 + 10 + n, f"r1u{n + 1}", "/teamsim/command"))
    record.events.append(
        RoverEvent(T0 + 300, "r1d1", "mission_phase", "imaging complete at 1300 s")
    )
    if milestone:
        record.events.append(
            RoverEvent(T0 + 500, "r1d2", "mission_phase", "3D map complete at 1750 s")
        )
    return record


def test_team_mapping_is_met_by_the_3d_map_and_failed_without_it() -> None:
    assert verdicts_of("team-mapping", team_record(True, 3)) == [Status.met, Status.met]
    assert verdicts_of("team-mapping", team_record(False, 3)) == [Status.failed, Status.failed]
    too_many = verdicts_of("team-mapping", team_record(True, 21))
    assert too_many == [Status.met, Status.failed]
