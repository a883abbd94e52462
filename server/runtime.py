"""What one app owns, as one typed object: `runtime_of(app)` (or `RuntimeDep` in a handler).

`create_app` builds it with the parts that need nothing running (settings, metrics, the
password hasher, revocations, the tuning of the team-sim host, the pose recorder and the
picture store: a test may replace those before the app starts). The app's lifespan
(`server.app`) sets the rest, in this order, and closes them in the reverse one: the
database, the bus, the change feed on it and the followers of single rows (open sockets),
the link's hub, the team-sim host, the pose and picture recorders. Reading one of those
before the app has started raises AttributeError.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from starlette.applications import Starlette
from starlette.requests import HTTPConnection

from server.core.metrics import Metrics
from server.core.revocations import Revocations
from server.core.security import PasswordHasher
from server.core.settings import Settings
from server.objectives.recorder import RecorderConfig
from server.runs.pictures import PictureLimits
from server.teamsim_host.config import HostConfig

if TYPE_CHECKING:
    from server.core.change_events import ChangeFeed, RowFollowers
    from server.core.database import Database
    from server.link.bus import Bus
    from server.link.hub import Hub
    from server.objectives.recorder import PoseRecorder
    from server.runs.picture_recorder import PictureRecorder
    from server.runs.pictures import PictureStore
    from server.teamsim_host.host import TeamsimHost


@dataclass(eq=False)
class Runtime:
    settings: Settings
    metrics: Metrics
    hasher: PasswordHasher
    revocations: Revocations = field(default_factory=Revocations)
    teamsim_config: HostConfig = field(default_factory=HostConfig)
    recorder_config: RecorderConfig = field(default_factory=RecorderConfig)
    picture_limits: PictureLimits = field(default_factory=PictureLimits)

    # while the app runs (set by its lifespan)
    db: Database = field(init=False)
    bus: Bus = field(init=False)
    change_feed: ChangeFeed = field(init=False)
    row_followers: RowFollowers = field(init=False)  # open sockets follow their rows here
    hub: Hub = field(init=False)
    teamsim_host: TeamsimHost = field(init=False)
    pose_recorder: PoseRecorder = field(init=False)
    picture_store: PictureStore = field(init=False)
    picture_recorder: PictureRecorder = field(init=False)
    running: bool = field(default=False, init=False)  # between start-up and shut-down


def runtime_of(owner: Starlette | HTTPConnection) -> Runtime:
    """The runtime of an app, or of the app a request or websocket came to."""
    app = owner.scope["app"] if isinstance(owner, HTTPConnection) else owner
    state = app.state
    # read from the state's own dict: `state.runtime` first fails as an ordinary attribute
    # and then goes to `State.__getattr__`, twice the rest of this on every request
    # (Starlette's attribute, read as Starlette reads it; as any attribute if it goes away)
    values = getattr(state, "_state", None)
    runtime = values.get("runtime") if type(values) is dict else getattr(state, "runtime", None)
    if not isinstance(runtime, Runtime):
        raise TypeError("this app was not built by server.app.create_app")
    return runtime
