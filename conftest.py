"""Root test configuration: the tests marked ``slow`` run only with ``--all``.

``python3 -m pytest`` runs the fast tests (a few minutes); ``python3 -m pytest --all``
runs every test, the slow learning runs and reproductions included, and is the README's
test command, so CI runs all of them. ``-m EXPR`` selects by marker as usual and then
overrides this default (``-m slow`` runs only the slow ones).
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--all",
        action="store_true",
        default=False,
        help="also run the tests marked slow (CI and the README's test command do)",
    )


#: Files whose tests take longest together (minutes: ``pytest --all --durations=25``), run
#: first, so that with one worker per core (pytest-xdist, ``--dist loadfile
#: --no-loadscope-reorder``: files handed out in this order) the rest runs beside them
#: instead of after them. The order changes when a test runs, never its result.
LONGEST_FIRST = ("tests/test_reproduce.py",)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))  # stable
    if config.getoption("--all") or config.option.markexpr:
        return
    slow = [item for item in items if item.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item.get_closest_marker("slow") is None]
