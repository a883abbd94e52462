"""The link's fixtures (a served world), for the hardening tests of the link."""

from tests.server.link.conftest import world, world_factory

__all__ = ["world", "world_factory"]
