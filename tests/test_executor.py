"""standup.executor: the same results serially, on local processes and on a Dask LocalCluster; errors
named (a task that raises, a worker that dies, a scheduler that cannot be reached), never a hang.  A
small robustness study (sim/robustness.py) and an OCP sweep (standup/sweep.py) give EQUAL results on
every executor (each item carries its own seed)."""
import os
import socket
import time

import numpy as np
import pytest

from standup.executor import Executor, SchedulerError, TaskError, WorkerDied

pytest.importorskip("distributed")


def square(x):
    if x == 7:
        raise ValueError(f"seven is refused (got {x})")
    return x * x


def offset(common, x):
    return common["base"] + x


def die_on_three(x):
    if x == 3:
        os._exit(3)            # a worker that dies (as one killed by the OOM killer or a crash in C)
    return x


def slow_then_fail(x):
    if x == 0:
        raise RuntimeError("first item fails")
    time.sleep(5)              # the others would take long: the error must not wait for them
    return x


@pytest.fixture(scope="module")
def cluster():
    """One Dask LocalCluster of two single-threaded worker processes for the module; a task that kills
    its worker is not retried (allowed-failures 0), so a dying worker is reported at once."""
    import dask
    from distributed import LocalCluster
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
            yield c.scheduler_address


@pytest.fixture(scope="module")
def executors(cluster):
    """serial, 2 local processes, Dask (the cluster): kept open for the module."""
    exs = {"serial": Executor(workers=1), "processes": Executor(workers=2), "dask": Executor(cluster)}
    yield exs
    for ex in exs.values():
        ex.close()


def test_kinds_and_workers(executors):
    assert [executors[k].kind for k in ("serial", "processes", "dask")] == ["serial", "processes", "dask"]
    assert executors["dask"].workers == 2 and executors["processes"].workers == 2
    with pytest.raises(ValueError, match="workers"):
        Executor(workers=-1)


@pytest.mark.parametrize("kind", ["serial", "processes", "dask"])
def test_map_is_ordered_with_a_common_argument_and_reports_progress(executors, kind):
    ex = executors[kind]
    items = [5, 3, 9, 0, 2, 8, 1, 4, 6]
    assert ex.map(square, items) == [25, 9, 81, 0, 4, 64, 1, 16, 36]
    seen = []
    assert ex.map(offset, items, common={"base": 100}, progress=lambda d, n: seen.append((d, n))) == \
        [105, 103, 109, 100, 102, 108, 101, 104, 106]
    assert seen[-1] == (9, 9) and all(n == 9 for _, n in seen)
    assert ex.map(square, []) == []


@pytest.mark.parametrize("kind", ["serial", "processes", "dask"])
def test_a_task_that_raises_names_the_item_and_the_error(executors, kind):
    ex = executors[kind]
    with pytest.raises(TaskError) as err:
        ex.map(square, [1, 2, 7, 3])
    e = err.value
    assert e.index == 2 and e.item == "7" and e.error_type == "ValueError" and "seven is refused" in e.error
    assert "item 2 (7) failed: ValueError: seven is refused" in str(e) and "square" in e.remote_traceback
    assert ex.map(square, [2, 3]) == [4, 9]            # the executor still works


def test_an_error_does_not_wait_for_the_other_items(executors):
    t0 = time.perf_counter()
    with pytest.raises(TaskError, match="first item fails"):
        executors["processes"].map(slow_then_fail, list(range(4)))
    assert time.perf_counter() - t0 < 4.0
    assert executors["processes"].map(square, [3]) == [9]


@pytest.mark.parametrize("kind", ["processes", "dask"])
def test_a_worker_that_dies_is_reported(executors, kind):
    ex = executors[kind]
    with pytest.raises(WorkerDied, match="died") as err:
        ex.map(die_on_three, list(range(6)))
    msg = str(err.value)
    # the items named are those that may have killed it: item 3 among them, the finished ones not
    named = msg.split("items ", 1)[1].split(" (first")[0]
    spans = [tuple(int(v) for v in part.split("-")) for part in named.replace(" and", "").split(", ")
             if part[0].isdigit() and "more" not in part]
    assert any(sp[0] <= 3 <= sp[-1] for sp in spans), msg
    time.sleep(0.5 if kind == "dask" else 0)           # the nanny restarts the worker
    assert ex.map(square, [1, 2, 3]) == [1, 4, 9]


def test_a_pool_broken_before_a_chunk_is_submitted_is_a_dead_worker(executors):
    """A worker that dies while the chunks are still being submitted breaks the pool under the submission
    (``submit`` raises, no future does): that is the same dead worker, said by name, and the next map works.
    Made deterministic by breaking the pool first (CI once saw the race: BrokenProcessPool escaped)."""
    from concurrent.futures.process import BrokenProcessPool
    ex = executors["processes"]
    f = ex._processes().submit(die_on_three, 3)
    with pytest.raises(BrokenProcessPool):
        f.result()
    with pytest.raises(WorkerDied, match="a worker process died .* unfinished items 0"):
        ex.map(square, list(range(4)))
    assert ex.map(square, [1, 2, 3]) == [1, 4, 9]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_named_within_the_timeout():
    addr = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.perf_counter()
    with pytest.raises(SchedulerError, match=f"--scheduler {addr}: nothing answers at 127.0.0.1:"):
        Executor(addr, timeout=1.0)
    assert time.perf_counter() - t0 < 8


@pytest.mark.parametrize("addr", ["notanaddress", "garbage://::", "tcp://host", "tcp://h:99999", ""])
def test_a_malformed_scheduler_address_is_refused_at_once(addr):
    t0 = time.perf_counter()
    with pytest.raises(SchedulerError, match="not a scheduler address; use tcp://HOST:PORT"):
        Executor._connect(type("E", (), {"scheduler": addr, "timeout": 1.0})())
    assert time.perf_counter() - t0 < 1


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n"])
def test_a_listener_that_is_not_a_dask_scheduler_is_named_not_a_hang(reply):
    """Something accepts the connection but never answers (or answers HTTP): a SchedulerError within the
    deadline (probe: it hung, or ended in a 3 EiB allocation traceback)."""
    import threading
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(5)
    port = srv.getsockname()[1]
    stop = threading.Event()

    def serve():
        srv.settimeout(0.2)
        conns = []
        while not stop.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            if reply:
                c.sendall(reply)
        for c in conns:
            c.close()
    th = threading.Thread(target=serve, daemon=True)
    th.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(SchedulerError, match=f"127.0.0.1:{port} accepts connections but is not a Dask scheduler"):
            Executor(f"tcp://127.0.0.1:{port}", timeout=1.0)
    finally:
        stop.set()
        th.join(2)
        srv.close()
    assert time.perf_counter() - t0 < 10


def test_from_config_command_line_over_the_table():
    cfg = {"compute": {"scheduler": "", "workers": 1}}
    with Executor.from_config(cfg) as ex:
        assert ex.kind == "serial"
    with Executor.from_config(cfg, workers=2) as ex:
        assert ex.kind == "processes" and ex.workers == 2


# --- what the sweeps send: a robustness study and an OCP sweep equal on every executor -----------------
@pytest.fixture(scope="module")
def study_plan():
    """A short posture plan (0.8 s, minimum jerk) of the default model on HOAP-3's numbers, with a
    re-plan spec (the chair-model OCP, N = 30)."""
    from derive import Model
    from hoap3 import load_robot
    from humans import build_cohort
    from ocp.collocation import OCPConfig
    from ocp.problem import hoap3_problem
    from sim.plans import posture_plan
    from sim.robustness import ReplanSpec, StudyPlan
    model = Model.load()
    robot = load_robot()
    t, q, qd, qdd = posture_plan(model, t_lean=0.35, duration=0.8)
    tg = build_cohort(n_trials=2).target
    prob = hoap3_problem(tg.s, tg.mean, params=robot.model_params(model), zmp_margin=0.025, torque_margin=0.85,
                         q_start=q[0], q_end=q[-1])
    spec = ReplanSpec(prob, OCPConfig(chair=True, n_intervals=30), duration=0.8)
    return StudyPlan(t, q, qd, qdd, prob.params, prob.u_max, prob.support, 0.4, model.name, str(model.root),
                     model.hash, 1, spec, settle_s=0.05)


def _without_wall(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows]


def test_robustness_study_is_equal_on_every_executor(executors, study_plan):
    """Four runs: nominal, masses and lengths +-10 % per link, a chair 1 cm higher re-planned, 1-5 cycles
    of delay: the rows (verdicts, every number, the draws) of the processes and of Dask (given the
    runs in reverse order) EQUAL the serial ones."""
    from sim.robustness import Perturbation, run_items, study_items
    perts = [Perturbation("nominal"), Perturbation("ml", mass=(0.9, 1.1), length=(0.9, 1.1), per_link=True),
             Perturbation("chair re-planned", chair_cm=(1.0, 1.0), replan=True),
             Perturbation("delay", delay_cycles=(1, 5))]
    items = study_items(perts, 4, seed=3)
    serial = _without_wall(run_items(study_plan, items, executors["serial"]))
    assert [r["perturbation"] for r in serial] == ["nominal", "ml", "chair re-planned", "delay"]
    assert len({r["seed"] for r in serial}) == 4 and len(set(serial[1]["draw"]["mass"])) == 3
    assert all(r["error"] is None for r in serial), serial
    assert all(r["final_error_deg"] is not None for r in serial)
    assert _without_wall(run_items(study_plan, items, executors["processes"])) == serial
    assert _without_wall(run_items(study_plan, items[::-1], executors["dask"])) == serial[::-1]


def test_ocp_sweep_is_equal_on_every_executor(executors):
    """Three problems (the default, torque limits x1.2, duration 2.5 s), one start each (N = 30): the
    rows of the processes and of Dask equal the serial ones (KL, iterations, verdicts)."""
    from humans import build_cohort
    from ocp.collocation import OCPConfig
    from ocp.problem import hoap3_problem
    from standup.sweep import ocp_sweep
    tg = build_cohort(n_trials=2).target
    prob = hoap3_problem(tg.s, tg.mean)
    problems = {"default": prob, "torque x1.2": prob.with_(u_max=prob.u_max * 1.2),
                "duration 2.5 s": prob.with_(duration=2.5)}
    cfg = OCPConfig(n_intervals=30)

    def strip(rows):
        return [{k: v for k, v in r.items() if "wall" not in k} for r in rows]
    serial = strip(ocp_sweep(problems, cfg, executor=executors["serial"]))
    assert [r["name"] for r in serial] == list(problems) and all(r["success"] for r in serial), serial
    assert len({r["kl"] for r in serial}) == 3 and all(np.isfinite(r["kl"]) for r in serial)
    for kind in ("processes", "dask"):
        assert strip(ocp_sweep(problems, cfg, executor=executors[kind])) == serial, kind


def test_identification_bootstrap_is_equal_on_every_executor(executors):
    """The block bootstrap's refits (plain-data jobs: the model by name) on local processes and on Dask
    give the serial refits exactly (three resamples of the shared run, seed 4)."""
    from conftest import need_shared
    from hoap3.identify import bootstrap, identify_lsq, load_identification_data
    data = load_identification_data(need_shared() / "data" / "hoap3")
    theta = identify_lsq(data).theta
    serial = bootstrap(data, theta, n=3, seed=4, map=executors["serial"].map)
    assert serial["n"] == 3 and all(v > 0 for v in serial["std"].values())
    for kind in ("processes", "dask"):
        assert bootstrap(data, theta, n=3, seed=4, map=executors[kind].map) == serial, kind


def test_worker_count_capped_by_the_tasks_and_refused_above_the_machines_limit(monkeypatch):
    """At most MAX_WORKERS_PER_CORE (4) local processes per core, else a ValueError naming the count
    and the limit; a map starts no more processes than it has chunks (3 items: 3 processes of 8)."""
    from standup import executor as exm
    monkeypatch.setattr(exm, "default_workers", lambda: 2)
    assert exm.max_local_workers() == 8
    with pytest.raises(ValueError, match=r"^workers = 9: more local worker processes than this machine can use "
                                         r"\(at most 8: 4 per core, 2 cores here; 0: one per core\)"):
        Executor(workers=9)
    with pytest.raises(ValueError, match=r"^--workers 1000: more local"):
        exm.check_workers(1000, "--workers")
    with pytest.raises(ValueError, match=r"^workers = True: an integer >= 0"):
        exm.check_workers(True)
    assert exm.check_workers(8) == 8 and exm.check_workers(0) == 0 and exm.check_workers(None) == 0
    with Executor(workers=8) as ex:
        assert ex.describe() == "8 local processes"
        assert ex.describe(3) == "3 local processes (one per task; 8 allowed)" and ex.describe(1) == "1 local process (one per task; 8 allowed)"
        assert ex.map(square, [1, 2, 3]) == [1, 4, 9]
        assert 1 <= len(ex._pool._processes) <= 3            # processes start on demand, one per chunk at most
