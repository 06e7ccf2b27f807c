"""Serial, process and (when installed) Ray backends give the same results; failures are contained."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conav.core.errors import InputError
from conav.eval.parallel import run_tasks, task_identity
from conav.eval.results import is_error

TESTS_DIR = str(Path(__file__).resolve().parent)


def toy(task: dict[str, Any]) -> dict[str, Any]:
    """A deterministic stand-in for run_episode: a seeded random walk, scored."""
    rng = np.random.default_rng([task["seed"], task["i"]])
    steps = rng.normal(size=(200, 2)).cumsum(axis=0)
    return {
        "episode_id": str(task["i"]),
        "seed": task["seed"],
        "dtg": float(np.hypot(*steps[-1])),
        "path": float(np.hypot(*np.diff(steps, axis=0).T).sum()),
        "threads": os.environ.get("OMP_NUM_THREADS"),
    }


def flaky(task: dict[str, Any]) -> dict[str, Any]:
    if task["i"] == 3:
        raise ValueError(f"bad episode {task['i']}")
    return toy(task)


def dies_once(task: dict[str, Any]) -> dict[str, Any]:
    """Kills its worker process on its first attempt (a marker file remembers the attempt)."""
    if task.get("marker"):
        marker = Path(task["marker"])
        if not marker.exists():
            marker.write_text("died once")
            os._exit(1)
    return toy(task)


def always_dies(task: dict[str, Any]) -> dict[str, Any]:
    if task["i"] == 1:
        os._exit(3)
    time.sleep(0.05)
    return toy(task)


def tasks(n: int = 8, seed: int = 7) -> list[dict[str, Any]]:
    return [{"i": i, "seed": seed} for i in range(n)]


def by_id(records: Iterator[dict[str, Any]] | list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    out = {}
    for r in records:
        r = {k: v for k, v in r.items() if k not in ("threads", "ray_node")}
        out[r["episode_id"]] = r
    return out


def test_serial_and_process_agree() -> None:
    serial = list(run_tasks(tasks(), toy, backend="serial", progress=False))
    assert [r["episode_id"] for r in serial] == [str(i) for i in range(8)]  # serial keeps order
    proc = list(run_tasks(tasks(), toy, backend="process", workers=2, progress=False))
    assert by_id(proc) == by_id(serial)
    # single-threaded workers unless told otherwise
    assert {r["threads"] for r in proc} == {os.environ.get("OMP_NUM_THREADS", "1")}
    # another seed really changes results (the comparison above can fail)
    assert by_id(run_tasks(tasks(seed=8), toy, progress=False)) != by_id(serial)


def test_raising_task_is_reported_and_the_rest_finish() -> None:
    for backend in ("serial", "process"):
        out = list(run_tasks(tasks(6), flaky, backend=backend, workers=2, retries=2, progress=False))
        errors = [r for r in out if is_error(r)]
        assert len(out) == 6 and len(errors) == 1, backend
        err = errors[0]
        assert err["i"] == 3 and err["task_index"] == 3 and err["attempts"] == 3
        assert err["error"] == "ValueError: bad episode 3" and err["error_type"] == "ValueError"
        assert "bad episode" in err["traceback"]
        assert by_id(r for r in out if not is_error(r)) == by_id(toy(t) for t in tasks(6) if t["i"] != 3), (
            backend
        )


def test_process_worker_death_is_retried(tmp_path: Path) -> None:
    ts = tasks(5)
    ts[2] = {**ts[2], "marker": str(tmp_path / "m")}
    out = list(run_tasks(ts, dies_once, backend="process", workers=2, retries=1, progress=False))
    assert not [r for r in out if is_error(r)]
    assert (tmp_path / "m").exists()
    assert by_id(out) == by_id(toy(t) for t in tasks(5))


def test_process_worker_that_always_dies_is_charged_alone() -> None:
    out = list(run_tasks(tasks(5), always_dies, backend="process", workers=2, retries=1, progress=False))
    errors = [r for r in out if is_error(r)]
    assert [e["i"] for e in errors] == [1]
    assert errors[0]["attempts"] == 2 and "worker process died" in errors[0]["error"]
    # its neighbours, killed with it, were rerun and are not charged
    assert by_id(r for r in out if not is_error(r)) == by_id(toy(t) for t in tasks(5) if t["i"] != 1)


def test_bad_arguments() -> None:
    with pytest.raises(InputError, match="backend"):
        list(run_tasks(tasks(1), toy, backend="dask"))
    with pytest.raises(InputError, match="workers"):
        list(run_tasks(tasks(1), toy, backend="process", workers=0))
    assert list(run_tasks([], toy, backend="process", workers=2)) == []


def test_task_identity() -> None:
    class T:
        key = ("procedural:1", "4", "greedy", 2, 0, None, None, None, None)

    assert task_identity(T()) == {
        "scene": "procedural:1",
        "episode_id": "4",
        "planner": "greedy",
        "robots": 2,
        "seed": 0,
    }

    class V:
        key = ("procedural:1", "4", "vlm", 2, 0, "m", "semantic", "none", None)

    assert task_identity(V())["vlm_images"] == "none"
    assert task_identity({"i": 1}) == {"i": 1}
    assert set(task_identity(object())) == {"task"}


# --------------------------------------------------------------------------------------------- ray
@pytest.fixture(scope="module")
def ray_local() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    path = os.pathsep.join(p for p in (TESTS_DIR, os.environ.get("PYTHONPATH")) if p)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": "1"}},
    )
    yield ray
    ray.shutdown()


def test_ray_matches_serial(ray_local: Any) -> None:
    serial = by_id(run_tasks(tasks(), toy, progress=False))
    on_ray = list(run_tasks(tasks(), toy, backend="ray", workers=2, progress=False))
    assert by_id(on_ray) == serial
    node = ray_local.get_runtime_context().get_node_id()
    assert {r["ray_node"] for r in on_ray} == {node}, "each line names the node that ran it"


def test_ray_retries_a_dead_worker_and_reports_errors(ray_local: Any, tmp_path: Path) -> None:
    ts = tasks(4)
    ts[1] = {**ts[1], "marker": str(tmp_path / "m")}
    out = list(run_tasks(ts, dies_once, backend="ray", workers=2, retries=1, progress=False))
    assert (tmp_path / "m").exists()
    assert by_id(out) == by_id(toy(t) for t in tasks(4))
    out = list(run_tasks(tasks(5), flaky, backend="ray", workers=2, retries=1, progress=False))
    errors = [r for r in out if is_error(r)]
    assert len(out) == 5 and [e["i"] for e in errors] == [3]
    assert errors[0]["error"] == "ValueError: bad episode 3" and errors[0]["attempts"] == 2


def dies_always(task: dict[str, Any]) -> dict[str, Any]:
    os._exit(5)


def test_process_workers_that_never_finish_anything_stop_the_run() -> None:
    with pytest.raises(RuntimeError, match="died 4 times in a row"):
        list(run_tasks(tasks(10), dies_always, backend="process", workers=1, retries=0, progress=False))


WORKER_TASK = """
import os, time
from pathlib import Path

def sleeper(task):
    Path(task["dir"], f"worker-{os.getpid()}").write_text("running")
    time.sleep(120)
    return {"episode_id": str(task["i"])}
"""

DRIVER = """
import sys
from conav.eval.parallel import run_tasks
from killed_tasks import sleeper
if __name__ == "__main__":
    tasks = [{"i": i, "dir": sys.argv[1]} for i in range(4)]
    for _ in run_tasks(tasks, sleeper, backend="process", workers=2, progress=False):
        pass
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead too (its parent, the killed driver, cannot reap it; init will)
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(") ", 1)[1][0] != "Z"


def test_process_workers_end_when_the_eval_is_killed(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys

    (tmp_path / "killed_tasks.py").write_text(WORKER_TASK)
    (tmp_path / "driver.py").write_text(DRIVER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    driver = subprocess.Popen([sys.executable, str(tmp_path / "driver.py"), str(tmp_path)], env=env)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("worker-*"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        pids = [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]
        assert len(pids) == 2, "the two workers did not start"
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
        deadline = time.monotonic() + 15
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [p for p in pids if _alive(p)], "workers outlived the killed eval"
    finally:
        if driver.poll() is None:
            driver.kill()
