"""Fixtures shared by the whole suite."""

from __future__ import annotations

import os

# the tests build their own settings; nothing from the developer's environment leaks in
for _name in list(os.environ):
    if _name.startswith("MARSYARD_"):
        del os.environ[_name]
