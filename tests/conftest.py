"""Suite-wide pytest set-up: the order in which `make test`'s two workers (pytest-xdist) take the test files.

`make test` runs ``pytest -n 2 --dist loadfile --no-loadscope-reorder``: each file runs whole on one worker, and a
worker takes the next file, in collection order, when it is almost done with its own. The end-to-end file (one DVC
run of the whole pipeline, most of the suite's time) therefore goes first, and the other files holding slow tests
next, so that the second worker runs the rest beside them instead of the slow files starting last. A plain
``pytest`` (no workers) keeps the usual order.
"""

from __future__ import annotations

import pytest

FIRST = "test_e2e.py"


def _file_rank(item: pytest.Item, slow_files: set[str]) -> int:
    name = item.path.name
    return 0 if name == FIRST else 1 if name in slow_files else 2


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not hasattr(config, "workerinput"):   # only on xdist's workers, whose collection the scheduler follows
        return
    slow_files = {item.path.name for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: _file_rank(item, slow_files))   # stable: each file's own order is kept
