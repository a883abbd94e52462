"""Every model of the server, imported so that Alembic sees the whole metadata.

Each domain adds its `models` module here.
"""

from server.accounts import models as accounts_models
from server.classes import models as classes_models
from server.core import change_counters as change_counters_models
from server.core.database import Base
from server.link import models as link_models
from server.missions import models as missions_models
from server.objectives import models as objectives_models
from server.rovers import models as rovers_models
from server.runs import models as runs_models
from server.yards import models as yards_models

__all__ = [
    "Base",
    "accounts_models",
    "change_counters_models",
    "classes_models",
    "link_models",
    "missions_models",
    "objectives_models",
    "rovers_models",
    "runs_models",
    "yards_models",
]
