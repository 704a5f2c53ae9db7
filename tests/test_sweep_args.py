"""``a..b`` ranges on the command line."""

import pytest

from tactilegcn.config.overrides import expand_ranges


def test_inclusive_range():
    assert expand_ranges(["model.depth=1..3"]) == ["model.depth=1,2,3"]
    assert expand_ranges(["model.depth=1..10"]) == [
        f"model.depth={','.join(map(str, range(1, 11)))}"
    ]


def test_mixed_lists_and_passthrough():
    argv = ["-m", "graph.k=0,1..3,5", "model.depth=range(1,11)", "train=ci", "x=[1,2]", "y=a..b"]
    assert expand_ranges(argv) == [
        "-m",
        "graph.k=0,1,2,3,5",
        "model.depth=range(1,11)",
        "train=ci",
        "x=[1,2]",
        "y=a..b",
    ]
    assert expand_ranges(["+extra.v=-1..1"]) == ["+extra.v=-1,0,1"]


def test_empty_range_is_an_error():
    with pytest.raises(ValueError, match="empty range '3..1'"):
        expand_ranges(["model.depth=3..1"])
