"""Shared fixtures: the repository root and the `wsmap` command-line program."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def wsmap_bin():
    """The CLI to compare against: $WSMAP_BIN, else the workspace's debug or release build."""
    env = os.environ.get("WSMAP_BIN")
    if env:
        return env
    for p in (ROOT / "target/debug/wsmap", ROOT / "target/release/wsmap"):
        if p.exists():
            return str(p)
    return shutil.which("wsmap")


@pytest.fixture(scope="session")
def root():
    return ROOT


@pytest.fixture(scope="session")
def cli():
    b = wsmap_bin()
    if b is None:
        if os.environ.get("CI"):
            pytest.fail("CI must build the wsmap CLI before pytest (cargo test does)")
        pytest.skip("no wsmap CLI: build it (cargo build -p wsmap-cli) or set WSMAP_BIN")
    return b
