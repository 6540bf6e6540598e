"""Fuzzing and fault suite: the helpers live in ``fuzzlib`` (also used by ``tools/fuzz.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from fuzzlib import BASES


@pytest.fixture
def scenario(tmp_path: Path):
    """Write base scenario ``name`` (or given text) to a file; return its path."""

    def make(name_or_text: str = "head_on", fname: str = "scn.yaml") -> Path:
        p = tmp_path / fname
        p.write_text(BASES.get(name_or_text, name_or_text))
        return p

    return make
