"""Shared fixtures of the localization tests."""

from __future__ import annotations

import cv2
import pytest

from localization.yard import Yard, load_yard

cv2.setNumThreads(1)


@pytest.fixture(scope="session")
def mini() -> Yard:
    return load_yard("mini")


@pytest.fixture(scope="session")
def main_yard() -> Yard:
    return load_yard("main")
