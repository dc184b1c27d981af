"""How the suite is spread over processes: pytest-xdist's ``-n auto --dist loadgroup``, as the
README's test command runs it.

Each test file is one group, run whole by one worker, so its module fixtures and its jitted
kernels are made once. Files that compile the same kernel (the default detector on the same
short recording) share a group. Most of the suite's time is XLA compilation, which runs on
one core, so two workers on two cores take little more than half the time of one. The groups
that compile most are queued first, so neither worker is left with a long one at the end.
"""

from __future__ import annotations

import os

import pytest

# every run compiles afresh (tests that count compilations mean what they say) and leaves the
# user's persistent cache alone; tests/test_compile_cache.py turns it on in a subprocess
os.environ["JAXHAND_CACHE_DIR"] = "off"

SHARED = {"test_cli_errors": "detector", "test_detect": "detector", "test_recovery": "detector"}
"""Files that share a compilation: their group."""
FIRST = ("test_refine", "detector", "test_tracker", "test_calibrate", "test_study",
         "test_camera_presets", "test_notebook", "test_evidence")  # fmt: skip
"""The groups that take longest (compiling), in the order they are queued."""


def _group(item) -> str:
    name = item.module.__name__.rpartition(".")[2]
    return SHARED.get(name, name)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    rank = {g: i for i, g in enumerate(FIRST)}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    # stable: a file's own tests keep their order
    items.sort(key=lambda item: rank.get(_group(item), len(FIRST)))
