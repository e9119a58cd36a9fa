"""The contract suites of console.testing, over every registered plugin; the wall-clock
bound of ``read`` and ``map`` (NON_BLOCKING_S) in ``timing``-marked tests of their own."""

from __future__ import annotations

import pytest

from console.testing import (
    check_backend,
    check_feedback,
    check_input_source,
    check_mapper,
    check_task,
)


def test_input_source_contract(input_plugin):
    check_input_source(input_plugin, timing=False)


@pytest.mark.timing
def test_input_source_read_never_blocks(input_plugin):
    check_input_source(input_plugin)


def test_mapper_contract(mapper_plugin):
    check_mapper(mapper_plugin, timing=False)


@pytest.mark.timing
def test_mapper_map_never_blocks(mapper_plugin):
    check_mapper(mapper_plugin)


def test_backend_contract(backend_plugin):
    if backend_plugin.requires_device:
        pytest.skip(f"{backend_plugin.name} drives hardware: its package's tests run the "
                    "contract against its simulator")
    check_backend(backend_plugin)


def test_task_contract(task_plugin):
    check_task(task_plugin)


def test_feedback_contract(feedback_plugin):
    check_feedback(feedback_plugin)
