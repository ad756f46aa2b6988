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
def _process_compilation_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """One persistent compilation cache for each test process (each xdist worker): a
    program that one test compiled (a closed loop, a bank, a search's experiments) is
    loaded, not compiled again, by every later test of the process and by the commands
    they run in it (``main([...])``, and the worker processes of ``reproduce``), which find
    the cache configured and use it, ``--no-cache`` or not. Commands run as subprocesses
    keep their own ``PTIRL_CACHE_DIR`` (below). It is the commands' own
    :func:`ptirl.compile_cache.compilation_cache`, for the whole session. The cache changes
    no number (``tests/test_compile_cache.py`` checks it and switches this cache off for its
    own tests); it only shortens the run. Not shared between xdist workers: JAX writes an
    entry in place, without a lock, so another process could read it half-written. The
    user's cache directory is never touched."""
    from ptirl.compile_cache import compilation_cache

    with compilation_cache(tmp_path_factory.getbasetemp() / "process-compilation-cache"):
        yield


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
    """Each test's ``PTIRL_CACHE_DIR`` is a directory of its own (created only if a command
    uses it), so that nothing is written to the user's cache directory; the commands use it
    where a test switches the process's cache above off (``tests/test_compile_cache.py``)
    and when they run as subprocesses."""
    digest = hashlib.sha256(request.node.nodeid.encode()).hexdigest()[:16]
    base = tmp_path_factory.getbasetemp() / "compilation-caches"
    monkeypatch.setenv("PTIRL_CACHE_DIR", str(base / digest))
