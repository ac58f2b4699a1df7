"""Shared fixtures: the repository root and the helictl command-line program."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def helictl_bin() -> str:
    """The helictl program: $HELICTL_BIN, target/release/helictl, or helictl on PATH.
    Under CI (CI set) a missing program is a failure, not a skip."""
    for candidate in (
        os.environ.get("HELICTL_BIN"),
        str(ROOT / "target" / "release" / "helictl"),
        shutil.which("helictl"),
    ):
        if candidate and Path(candidate).is_file():
            return candidate
    if os.environ.get("CI"):
        pytest.fail("the helictl program is needed: set HELICTL_BIN")
    pytest.skip("the helictl program is not built (cargo build --release)")
