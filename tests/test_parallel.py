"""Whole runs in parallel: results whatever the backend, errors that name the run, dead workers retried once."""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

import pytest

from grammargrasp.errors import InputError
from grammargrasp.parallel import RunsFailed, check_backend, map_unordered


def square(x: int) -> int:
    return x * x


def refuse_three(x: int) -> int:
    if x == 3:
        raise InputError("three is not allowed")
    return x


def die_once(item: tuple[int, str]) -> int:
    """Kills its worker the first time it sees item 2 (a marker file remembers), then succeeds."""
    x, marker = item
    if x == 2 and not Path(marker).exists():
        Path(marker).write_text("died")
        os._exit(1)
    return x


def always_die(x: int) -> int:
    if x == 1:
        os._exit(1)
    return x


@pytest.mark.parametrize("backend,workers", [("serial", 1), ("process", 2)])
def test_every_item_comes_back_once(backend, workers):
    out = dict(map_unordered(square, range(7), backend, workers))
    assert out == {i: i * i for i in range(7)}


def test_bad_input_in_a_worker_names_the_run():
    with pytest.raises(InputError, match=r"run item 3: three is not allowed"):
        list(map_unordered(refuse_three, range(6), "process", 2, describe=lambda x: f"item {x}"))


def test_a_dead_worker_is_retried_once(tmp_path):
    marker = str(tmp_path / "marker")
    items = [(i, marker) for i in range(5)]
    out = dict(map_unordered(die_once, items, "process", 2))
    assert sorted(out.values()) == [0, 1, 2, 3, 4] and Path(marker).exists()


def test_a_worker_that_dies_twice_is_reported_and_the_rest_delivered():
    got = []
    with pytest.raises(RunsFailed, match="run 1") as err:
        for item, r in map_unordered(always_die, range(4), "process", 2, describe=lambda x: f"run {x}"):
            got.append(r)
    assert err.value.names == ["run 1"]
    assert {0, 2, 3} <= set(got)  # an innocent run in flight with it may be retried, never lost


def test_backend_arguments_are_checked():
    with pytest.raises(InputError, match="unknown backend"):
        check_backend("mpi", 2)
    with pytest.raises(InputError, match="--workers"):
        check_backend("process", 0)
    with pytest.raises(InputError, match="--address"):
        check_backend("process", 2, "auto")


def test_ray_backend_gives_the_same_results():
    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed (pip install -e '.[ray]'): the Ray backend is tested where it is")
    # Ray's workers do not see the tests folder: only functions importable from installed packages run there
    try:
        out = dict(map_unordered(abs, [-3, 1, -2], "ray", 2))
        assert out == {-3: 3, 1: 1, -2: 2}
        with pytest.raises(InputError, match="run mpi: unknown backend"):
            list(map_unordered(partial(check_backend, workers=1), ["serial", "mpi"], "ray", 2,
                               describe=lambda x: f"run {x}"))
    finally:
        ray.shutdown()


def test_missing_ray_is_a_clear_error():
    try:
        import ray  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match=r"pip install -e '\.\[ray\]'"):
            check_backend("ray", 2)
    else:
        check_backend("ray", 2)  # installed: accepted
