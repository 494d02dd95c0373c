"""``--executor ray`` (issue #17): campaigns as Ray tasks on a local Ray, against the pool.

The Ray runs start a local Ray (``address="local"``, 2 CPUs) and shut it down; each costs a
few seconds of start-up on top of the jobs.
"""

from __future__ import annotations

import importlib.util
import json
import os
import socket
import sys
from pathlib import Path
from typing import Any

import pytest

from pepper_task.bench import jobs as bench_jobs
from pepper_task.bench.mission import WALL_FIELDS
from pepper_task.cli import main as cli_main

if importlib.util.find_spec("ray") is None:
    pytest.skip("ray is not installed (pip install -e '.[ray]')", allow_module_level=True)

# A Ray driver in a pytest process of its own (`make test`: `pytest -m ray`; pyproject's
# addopts leave these out of a plain `pytest`), away from the libqi tests (`-m qi`).
pytestmark = pytest.mark.ray


def _ray() -> Any:
    import ray

    return ray


@pytest.fixture
def by_value() -> Any:
    """This test module's functions travel to the Ray workers by value: the workers' Python
    path holds the installed project and the working directory, not ``tests/``."""
    module = sys.modules[__name__]
    _ray().cloudpickle.register_pickle_by_value(module)
    yield
    _ray().cloudpickle.unregister_pickle_by_value(module)


def stand_in_job(job: tuple[str, str]) -> dict[str, Any]:
    """A job of every kind the runner must handle. ``die_once``: the worker process kills
    itself (``os._exit``) on the first attempt, leaving a marker file, and succeeds on the
    retry; ``die``: it always does; ``raise``: the job raises; ``env``: the environment the
    worker runs with."""
    kind, marker = job
    if kind == "die_once":
        if not os.path.exists(marker):
            Path(marker).write_text(str(os.getpid()))
            os._exit(7)
        return {"kind": kind, "first_pid": int(Path(marker).read_text()), "pid": os.getpid()}
    if kind == "die":
        os._exit(9)
    if kind == "raise":
        raise RuntimeError("tracker exploded")
    names = (*bench_jobs._THREAD_VARS, bench_jobs.RENDER_AHEAD_VAR, "MUJOCO_GL")
    return {"kind": kind, "pid": os.getpid(), **{k: os.environ.get(k) for k in names}}


def test_lost_workers_are_retried_or_reported_never_dropped(
    tmp_path: Path, by_value: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    monkeypatch.delenv(bench_jobs.RENDER_AHEAD_VAR, raising=False)
    marker = str(tmp_path / "died_once")
    jobs = [("die_once", marker), ("die", ""), ("raise", ""), ("env", ""), ("env", "")]
    crashes: list[tuple[tuple[str, str], str]] = []
    seen: list[str] = []

    def on_crash(job: tuple[str, str], message: str) -> dict[str, Any]:
        crashes.append((job, message))
        return {"kind": job[0], "crashed": True, "error": message}

    out = bench_jobs.run_jobs(
        stand_in_job,
        jobs,
        2,
        on_result=lambda r, bar: seen.append(r["kind"]),
        progress=False,
        on_crash=on_crash,
        executor=bench_jobs.Executor("ray", max_retries=1),
    )
    assert not _ray().is_initialized()  # the local Ray is shut down
    assert [r["kind"] for r in out] == [k for k, _ in jobs]  # job order
    assert sorted(seen) == sorted(k for k, _ in jobs)  # every one reported as it finished
    # the lost worker was retried in a fresh process and the job succeeded
    assert "crashed" not in out[0] and out[0]["pid"] != out[0]["first_pid"]
    # still lost after the retry: a crash record of that job, saying so
    messages = dict(crashes)
    assert set(messages) == {("die", ""), ("raise", "")}
    assert messages[("die", "")].startswith(
        "worker lost on Ray (WorkerCrashedError) after 1 retries"
    )
    assert out[1] == {"kind": "die", "crashed": True, "error": messages[("die", "")]}
    # the job's own exception: not retried, the pool's message
    assert messages[("raise", "")] == "RuntimeError: tracker exploded"
    # the pool's environment: one BLAS/OpenMP thread, no render-ahead thread (two tasks in
    # flight), this process's MUJOCO_GL; a fresh worker process per task
    for env in out[3:]:
        assert {k: env[k] for k in bench_jobs._THREAD_VARS} == dict.fromkeys(
            bench_jobs._THREAD_VARS, "1"
        )
        assert env[bench_jobs.RENDER_AHEAD_VAR] == "0"
        assert env["MUJOCO_GL"] == "egl"
    assert out[3]["pid"] != out[4]["pid"]


def test_interrupts_and_errors_keep_the_finished_results_and_shut_ray_down(
    by_value: None,
) -> None:
    def stop(result: dict[str, Any], bar: object) -> None:
        raise KeyboardInterrupt

    jobs = [("env", "")] * 4
    out = bench_jobs.run_jobs(
        stand_in_job, jobs, 2, on_result=stop, progress=False, interruptible=True, executor="ray"
    )
    assert sum(r is not None for r in out) == 1
    assert next(r for r in out if r is not None)["OMP_NUM_THREADS"] == "1"
    assert not _ray().is_initialized()
    # a lost worker without on_crash: one clear error naming the job, and Ray shut down
    with pytest.raises(
        bench_jobs.AppError, match=r"job 0 failed: worker lost on Ray .* not retried"
    ):
        bench_jobs.run_jobs(
            stand_in_job,
            [("die", "")],
            1,
            progress=False,
            executor=bench_jobs.Executor("ray", max_retries=0),
        )
    assert not _ray().is_initialized()


def _mission(out: Path, *executor: str) -> int:
    return cli_main(
        [
            "bench", "mission", "--trials", "2", "--seed", "3", "--method", "pbvs6",
            "--jobs", "2", "--max-time", "6", "--gain-sweep-trials", "1",
            "--gain-sweep-time-limit", "2", "--no-plots", "--no-progress",
            "--out", str(out), *executor,
        ]
    )  # fmt: skip


def _strip(value: object) -> object:
    """The value without the fields that measure the machine."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in WALL_FIELDS}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines()]


@pytest.mark.slow
def test_a_campaign_on_ray_gives_the_pools_trials(tmp_path: Path) -> None:
    """2 missions (6 s simulated) and 4 gain-sweep hand trials, on the pool and on Ray."""
    pool, on_ray = tmp_path / "pool", tmp_path / "ray"
    assert _mission(pool) == 0
    assert _mission(on_ray, "--executor", "ray") == 0
    assert not _ray().is_initialized()
    trials_pool, trials_ray = _lines(pool / "trials.jsonl"), _lines(on_ray / "trials.jsonl")
    assert [(t["method"], t["seed"]) for t in trials_ray] == [("pbvs6", 3), ("pbvs6", 4)]
    assert not any(t["crashed"] for t in trials_ray)
    assert all(t["sim_time_s"] > 5.9 for t in trials_ray)  # ran to the --max-time cap
    assert all(t["wall_time_s"] > 0.0 for t in trials_ray)
    assert _strip(trials_ray) == _strip(trials_pool)  # per trial, every field but wall time
    sweep_pool = json.loads((pool / "gain_sweep.json").read_text())
    sweep_ray = json.loads((on_ray / "gain_sweep.json").read_text())
    assert set(sweep_ray) == {"linf=0.02", "linf=0.07", "linf=0.1", "tuned"}
    assert _strip(sweep_ray) == _strip(sweep_pool)
    meta = json.loads((on_ray / "summary.json").read_text())["meta"]
    assert (meta["executor"], meta["ray_address"], meta["unfinished_jobs"]) == ("ray", None, 0)
    assert not (on_ray / "trials.partial.jsonl").exists()  # complete: the stream is removed


def test_servo_bench_on_ray_gives_the_pools_results(tmp_path: Path) -> None:
    """2 hand-servo trials (3 s simulated each): the same JSON, byte for byte."""
    argv = ["bench", "servo", "--configs", "pbvs6", "--gains", "tuned", "--trials", "2",
            "--time-limit", "3", "--no-grasp", "--jobs", "2"]  # fmt: skip
    assert cli_main([*argv, "--out", str(tmp_path / "pool.json")]) == 0
    assert cli_main([*argv, "--executor", "ray", "--out", str(tmp_path / "ray.json")]) == 0
    pool = json.loads((tmp_path / "pool.json").read_text())
    on_ray = json.loads((tmp_path / "ray.json").read_text())
    assert on_ray["pbvs6"]["tuned"]["trials"] == 2
    assert [t["seed"] for t in on_ray["pbvs6"]["tuned"]["per_trial"]] == [0, 1]
    assert on_ray == pool


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize("bench", ["mission", "servo", "person"])
@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["--ray-address", "127.0.0.1:6379"], "--ray-address needs --executor ray"),
        (["--executor", "ray", "--ray-address", "nohost"], "--ray-address: expected HOST:PORT"),
        (["--executor", "ray", "--ray-address", "auto"], "--ray-address: expected HOST:PORT"),
        (["--executor", "ray", "--ray-address", "127.0.0.1:PORT"], "no Ray head answers"),
        (["--executor", "kubernetes"], "--executor"),
    ],
)
def test_bad_executor_options_are_one_line_exit_2(
    bench: str, argv: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    argv = [a.replace("PORT", str(_free_port())) for a in argv]
    try:
        code = cli_main(["bench", bench, *argv, "--trials", "1", "--out", str(tmp_path / "o")])
    except SystemExit as exc:  # argparse's own usage error
        code = int(exc.code or 0)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_without_ray_installed_executor_ray_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    for bench in ("mission", "servo", "person"):
        out = tmp_path / bench
        code = cli_main(["bench", bench, "--executor", "ray", "--trials", "1", "--out", str(out)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2
        assert err == [
            "pepper-task: error: --executor ray needs Ray, which is not installed: "
            "pip install -e '.[ray]'"
        ]
        assert not out.exists() or not any(out.iterdir())
