"""The one execution-options object of every streaming method."""

import pytest

from plantwise.errors import ModelError
from plantwise.identify import ESTIMATORS
from plantwise.linalg import Execution, as_execution


def test_default_execution_is_serial():
    assert as_execution(None) == Execution()
    assert not Execution(chunk_size=10, progress=True).distributed
    assert Execution(parallel=True).distributed and Execution(scheduler="tcp://127.0.0.1:1").distributed


@pytest.mark.parametrize(("options", "match"), [
    ({"client": object(), "parallel": True}, "at most one of"),
    ({"scheduler": "tcp://h:1", "parallel": True}, "at most one of"),
    ({"chunk_size": 0}, "chunk_size must be >= 1"),
    ({"chunk_size": 2.5}, "chunk_size must be >= 1"),
    ({"chunk_size": True}, "chunk_size must be >= 1"),
    ({"scheduler": 8786}, "scheduler must be an address"),
])
def test_inconsistent_options_are_model_errors(options, match):
    with pytest.raises(ModelError, match=match):
        Execution(**options)


def test_something_else_than_an_execution_is_refused():
    with pytest.raises(ModelError, match="plantwise.linalg.Execution"):
        as_execution({"chunk_size": 10})


def test_every_streaming_estimator_takes_the_same_execution_option():
    streaming = {name for name, spec in ESTIMATORS.items() if spec.streams}
    assert {"moesp", "n4sid", "cva", "p4sid"} <= streaming
    for name in streaming:
        option = ESTIMATORS[name].options["execution"]
        assert option.default is None and "Execution" in option.annotation
