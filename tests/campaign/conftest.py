"""Fixtures of the campaign tests (helpers: campaign_helpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from campaign_helpers import SMOKE


@pytest.fixture
def campaign_file(tmp_path):
    """Write a campaign file (TOML text) next to the test's outputs; smoke.toml by absolute path."""

    def write(text: str, name: str = "c.toml") -> Path:
        path = tmp_path / name
        path.write_text(text.replace("SMOKE", str(SMOKE)))
        return path

    return write
