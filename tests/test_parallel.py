"""Whole runs in parallel: results whatever the backend, errors that name the run, dead workers retried once."""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

import pytest

from grammargrasp.errors import InputError
from grammargrasp.parallel import RunsFailed, check_backend, map_unordered, next_item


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
        for _item, r in map_unordered(always_die, range(4), "process", 2, describe=lambda x: f"run {x}"):
            got.append(r)
    assert err.value.names == ["run 1"]
    assert {0, 2, 3} <= set(got)  # an innocent run in flight with it may be retried, never lost


def worker_pid(item: tuple[int, float]) -> int:
    import time

    time.sleep(item[1])
    return os.getpid()


def test_next_item_prefers_a_key_the_worker_has_met_then_the_queue_order():
    keys = ["a", "b", "a", "c", "b"]
    queue = [1, 3, 2, 4]
    assert next_item(queue, keys, {"a"}) == 2 and queue == [1, 3, 4]
    assert next_item(queue, keys, {"b"}) == 1 and queue == [3, 4]
    assert next_item(queue, keys, {"z"}) == 3 and queue == [4]  # nothing met: the first left


def test_next_item_leaves_a_key_another_worker_has_met_while_a_fresh_key_is_left():
    keys = ["a", "a", "b", "b"]
    queue = [0, 1, 2, 3]
    assert next_item(queue, keys, set(), claimed={"a"}) == 2 and queue == [0, 1, 3]
    assert next_item(queue, keys, {"b"}, claimed={"a", "b"}) == 3 and queue == [0, 1]
    assert next_item(queue, keys, {"b"}, claimed={"a", "b"}) == 0 and queue == [1]  # only "a" left: help with it


def test_affinity_every_item_comes_back_and_the_first_items_go_to_both_workers():
    items = [(0, 0.3), (1, 0.3)] + [(k, 0.01) for k in (0, 1) for _ in range(3)]
    got = list(map_unordered(worker_pid, items, "process", 2, affinity=lambda it: it[0]))
    assert sorted(it for it, _ in got) == sorted(items)
    first = {it: pid for it, pid in got if it[1] == 0.3}
    assert first[(0, 0.3)] != first[(1, 0.3)]


def test_with_affinity_a_free_worker_still_takes_other_keys():
    """One key only: both workers run it (no worker idles while items are left)."""
    items = [(0, 0.2)] * 6
    pids = {pid for _, pid in map_unordered(worker_pid, items, "process", 2, affinity=lambda it: it[0])}
    assert len(pids) == 2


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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.exists() and stat.read_text().split(")")[-1].split()[0] == "Z")  # a zombie is gone


@pytest.mark.parametrize("pool", ["simulator", "runner"])
def test_workers_exit_when_their_parent_is_killed(pool, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    script = {
        "simulator": "from grammargrasp.fingertips import default_fingertip\n"
                     "from grammargrasp.sim import GraspEvaluator, SimTarget, box_mesh\n"
                     "ev = GraspEvaluator(SimTarget(box_mesh(0.05)), default_fingertip('flat'), backend='process',"
                     " workers=2)\n"
                     "ev.evaluate([[0, 0, 0, 0, 1, 0, 0]] * 2)\n"
                     "pids = [p.pid for p in ev._pool._processes.values()]\n",
        "runner": "import time\nfrom grammargrasp.parallel import map_unordered\n"
                  "it = map_unordered(time.sleep, [60, 60], 'process', 2)\n"
                  "import threading; threading.Thread(target=lambda: list(it), daemon=True).start()\n"
                  "time.sleep(8)\nimport multiprocessing as mp\n"
                  "pids = [c.pid for c in mp.active_children()]\n",
    }[pool]
    out = tmp_path / "pids"
    code = script + f"open({str(out)!r}, 'w').write(' '.join(map(str, pids)))\nimport time; time.sleep(120)\n"
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 120
    while not (out.exists() and out.read_text()) and time.time() < deadline:
        assert proc.poll() is None, "the script failed before starting its workers"
        time.sleep(0.2)
    pids = [int(p) for p in out.read_text().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 15
    while any(_alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in pids), "workers outlived their killed parent"


def test_bench_pass_order_balances_drift():
    """bench experiments times its passes A B B A, so a drift linear in time adds the same to both sums."""
    from grammargrasp.commands.bench_experiments import pass_order

    assert pass_order(1) == [1, 2]
    assert pass_order(2) == [1, 2, 2, 1]
    assert pass_order(3) == [1, 2, 2, 1, 1, 2]
    order = pass_order(2)
    drift = [sum(k for k, w in enumerate(order) if w == n) for n in (1, 2)]  # pass index stands for time
    assert drift[0] == drift[1]


def test_bench_figures_split_the_speedup_into_busy_share_and_run_slowdown(tmp_path):
    """pass_figures by hand: 10 runs; 1 worker: passes of 100 and 110 s whose runs took 95 and 104 s; 2 workers:
    60 and 62 s whose runs took 110 and 114 s."""
    from grammargrasp.commands.bench_experiments import pass_figures, run_seconds

    f = pass_figures(10, {1: [100.0, 110.0], 2: [60.0, 62.0]}, {1: [95.0, 104.0], 2: [110.0, 114.0]})
    assert f["speedup_2_processes"] == round(210 / 122, 3)
    assert f["w1_busy_share"] == round(199 / 210, 3) and f["w2_busy_share"] == round(224 / 244, 3)
    assert f["run_seconds_2_over_1"] == round(224 / 199, 3)
    assert f["w1_runs_per_s"] == round(20 / 210, 3) and f["w2_seconds"] == 61.0
    (tmp_path / "timings.jsonl").write_text(
        '{"phase1": {"wall_time_s": 1.5}, "phase2": {"wall_time_s": 2.0}}\n'
        '{"phase1": {"wall_time_s": 4.0}, "phase2": {"wall_time_s": 0.25}}\n')
    assert run_seconds(tmp_path / "records.jsonl") == 7.75


_FORK_PROBE = """
import sys
import torch
from grammargrasp import parallel

MARK = {"v": 0}


def work(_):  # torch ops in the worker: with the parent's OpenMP pool asked for two threads, this would hang
    x = torch.randn(300, 300)
    torch.nn.functional.conv3d(torch.randn(1, 2, 8, 8, 8), torch.randn(3, 2, 3, 3, 3)).sum()
    return MARK["v"], torch.get_num_threads(), float((x @ x).sum()) == float((x @ x).sum())


if __name__ == "__main__":
    if sys.argv[1] == "threads":  # start torch's OpenMP pool in the parent
        torch.set_num_threads(2)
        (torch.randn(600, 600) @ torch.randn(600, 600)).sum()
    MARK["v"] = 7  # set at run time: a forked worker sees it, a spawned one imports this file afresh
    seen = {r for _, r in parallel.map_unordered(work, [0, 1, 2, 3], "process", 2, affinity=lambda x: x)}
    print(sorted(seen))
"""


@pytest.mark.parametrize("state", ["idle", "threads"])
def test_workers_are_forked_and_run_torch_on_one_thread(state: str, tmp_path: Path) -> None:
    # forked on Linux even when torch is imported, so a worker starts with the parent's modules; its torch
    # is set to one thread first, so even a parent whose OpenMP pool runs does not hang its workers
    import subprocess
    import sys

    script = tmp_path / "probe.py"
    script.write_text(_FORK_PROBE)
    r = subprocess.run([sys.executable, str(script), state], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[(7, 1, True)]"
