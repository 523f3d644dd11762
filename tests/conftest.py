"""Test-wide settings: the asset mirror beside the checkout, and a deterministic torch."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch

_MIRROR = Path(__file__).resolve().parents[1].parent / "shared" / "assets"
if "DEXGYS_ASSET_DIR" not in os.environ and (_MIRROR / "hands").is_dir():
    os.environ["DEXGYS_ASSET_DIR"] = str(_MIRROR)
# Tests never reach the network: a missing asset must fail loudly, not try a download.
os.environ.setdefault("DEXGYS_OFFLINE", "1")

import dexgys  # noqa: E402,F401  (chooses the GL backend before mujoco loads)

# OMP_NUM_THREADS wins when set (a busy machine runs faster on one thread per process).
torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS") or max(1, min(2, os.cpu_count() or 1))))


@pytest.fixture
def mirror() -> Path:
    """The asset mirror folder (shared/assets)."""
    path = Path(os.environ["DEXGYS_ASSET_DIR"])
    if not (path / "hands").is_dir():
        pytest.fail(f"asset mirror not found at {path}; set DEXGYS_ASSET_DIR")
    return path


def pytest_collection_modifyitems(config, items):
    """Slow end-to-end tests run only when asked for: `-m slow`, or DEXGYS_RUN_SLOW=1 (as `make test` does)."""
    if "slow" in (config.getoption("-m") or "") or os.environ.get("DEXGYS_RUN_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with -m slow or DEXGYS_RUN_SLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
