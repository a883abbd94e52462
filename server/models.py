"""Every model of the server, imported so that Alembic sees the whole metadata.

Each domain adds its `models` module here.
"""

from server.accounts import models as accounts_models
from server.core.database import Base

__all__ = ["Base", "accounts_models"]
