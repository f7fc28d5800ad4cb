"""Shared fixtures: the repository's folders and the command-line tool."""

import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
PROBLEMS = ROOT / "problems"


@pytest.fixture(scope="session")
def problems():
    return PROBLEMS


@pytest.fixture(scope="session")
def tandem_bin():
    """The `tandem` binary built by `cargo test --release` (or TANDEM_BIN).

    CI sets TANDEM_BIN, so the comparisons with the Rust tool never skip
    there; elsewhere a missing binary skips them."""
    path = os.environ.get("TANDEM_BIN") or str(ROOT / "target" / "release" / "tandem")
    if not os.path.exists(path):
        if os.environ.get("TANDEM_BIN"):
            pytest.fail(f"TANDEM_BIN={path} does not exist")
        found = shutil.which("tandem")
        if not found:
            pytest.skip("the tandem binary is not built (cargo build --release)")
        path = found
    return path
