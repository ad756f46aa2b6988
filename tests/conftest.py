"""Test configuration: hypothesis runs derandomised so CI is reproducible.

Set ``HYPOTHESIS_PROFILE=explore`` to search with fresh random seeds locally.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterator

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("explore", deadline=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session", autouse=True)
def _no_user_compilation_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Commands run by module- and session-scoped fixtures (set up before any test's own
    cache below) use a cache under the test run's temporary directory, never the user's."""
    before = os.environ.get("PTIRL_CACHE_DIR")
    os.environ["PTIRL_CACHE_DIR"] = str(tmp_path_factory.getbasetemp() / "compilation-cache")
    yield
    if before is None:
        os.environ.pop("PTIRL_CACHE_DIR", None)
    else:
        os.environ["PTIRL_CACHE_DIR"] = before


@pytest.fixture(autouse=True)
def _own_compilation_cache(
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Each test's commands get a compilation cache of their own (``PTIRL_CACHE_DIR``,
    created only if a command uses it): nothing is written to the user's cache directory,
    and no test runs faster or slower because another compiled the same program first."""
    digest = hashlib.sha256(request.node.nodeid.encode()).hexdigest()[:16]
    base = tmp_path_factory.getbasetemp() / "compilation-caches"
    monkeypatch.setenv("PTIRL_CACHE_DIR", str(base / digest))
