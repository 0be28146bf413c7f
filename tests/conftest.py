import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def scn():
    from cyberfree import paper_scenario

    return paper_scenario()


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    """Keep on-disk caches of the tests out of the user's home."""
    monkeypatch.setenv("CYBERFREE_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
