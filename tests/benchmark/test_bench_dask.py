"""jdr bench --dask: the rows of a serial run, contained failures, a worker killed mid-run, a client
killed and resumed, and nothing touched when the cluster is not usable."""

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from benchmark.bench import KEY, read_results
from jdr.cli import main

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install -e '.[dask]')")

REPO = Path(__file__).resolve().parents[2]

PLUGIN = '''
import os
import time
import jdr

def slow_bilinear(bayer, map_x, map_y, pattern, sigma, *, delay=0.3):
    """bilinear, slowly: gives a test time to kill something mid-run."""
    time.sleep(delay)
    return jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern=pattern)

def ends_its_process(bayer, map_x, map_y, pattern, sigma):
    os._exit(3)

def hangs(bayer, map_x, map_y, pattern, sigma):
    time.sleep(600)
'''


def _scores(rows):
    keys = [tuple(r[k] for k in KEY) for r in rows]
    assert len(keys) == len(set(keys)), "duplicate rows"
    return {tuple(r[k] for k in KEY): (r["status"], r["psnr"], r["ssim"], r["ciede2000"]) for r in rows}


@pytest.fixture
def cluster(dask_cluster):
    return dask_cluster


@pytest.fixture(scope="module")
def plugin(tmp_path_factory):
    path = tmp_path_factory.mktemp("plugin") / "cluster_plugin.py"
    path.write_text(PLUGIN)
    return path


def _bench(tiny_dataset, out, methods, *extra):
    return ["bench", "--data", str(tiny_dataset), "--methods", methods, "--sigmas", "0,15", "--quiet",
            "--out", str(out), *extra]


def test_rows_equal_a_serial_run(tiny_dataset, tmp_path, cluster):
    serial, dask = tmp_path / "serial.csv", tmp_path / "dask.csv"
    assert main(_bench(tiny_dataset, serial, "bilinear,joint")) == 0
    assert main(_bench(tiny_dataset, dask, "bilinear,joint", "--dask", cluster.scheduler_address)) == 0
    rows = read_results(dask)
    assert len(rows) == 4 * 2 * 2
    assert _scores(rows) == _scores(read_results(serial))
    assert {r["env_id"] for r in rows} == {read_results(serial)[0]["env_id"]}


def test_a_method_that_ends_its_process_or_hangs_costs_its_row(tiny_dataset, tmp_path, cluster, plugin):
    out = tmp_path / "out.csv"
    methods = f"{plugin}:ends_its_process,{plugin}:hangs,bilinear"
    start = time.monotonic()
    assert main(["bench", "--data", str(tiny_dataset), "--scenes", "planes", "--frames", "1", "--sigmas", "15",
                 "--methods", methods, "--timeout", "2", "--quiet", "--out", str(out),
                 "--dask", cluster.scheduler_address]) == 0
    status = {r["method"].rsplit(":", 1)[-1]: r for r in read_results(out)}
    assert status["ends_its_process"]["status"] == "failed"
    assert "ended its worker process (exit code 3)" in status["ends_its_process"]["error"]
    assert status["hangs"]["status"] == "failed" and "timed out after 2 s" in status["hangs"]["error"]
    assert status["bilinear"]["status"] == "ok", status["bilinear"]["error"]
    # the hang cost its --timeout from its method's start, not the 60 s a row may take to read its pair
    assert time.monotonic() - start < 30


def test_a_worker_killed_mid_run_loses_no_row(tiny_dataset, tmp_path, cluster, plugin):
    methods = f"hql,{plugin}:slow_bilinear"
    reference, out = tmp_path / "reference.csv", tmp_path / "out.csv"
    assert main(_bench(tiny_dataset, reference, methods)) == 0

    killed = []

    def kill_a_worker():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if out.exists() and out.read_text().count("\n") >= 3:  # header + 2 rows
                nanny = next(iter(cluster.workers.values()))
                pid = nanny.process.process.pid
                os.kill(pid, signal.SIGKILL)  # the worker process; its nanny starts another
                killed.append(pid)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_worker)
    killer.start()
    assert main(_bench(tiny_dataset, out, methods, "--dask", cluster.scheduler_address)) == 0
    killer.join()
    assert killed, "the kill should land mid-run"
    assert _scores(read_results(out)) == _scores(read_results(reference))  # every row, each once, all ok
    with distributed.Client(cluster) as client:  # the nanny's replacement, for the tests that follow
        client.wait_for_workers(2, timeout=60)


def test_a_killed_client_resumes_to_the_same_rows(tiny_dataset, tmp_path, cluster, plugin):
    methods = f"hql,{plugin}:slow_bilinear"
    reference, killed = tmp_path / "reference.csv", tmp_path / "killed.csv"
    assert main(_bench(tiny_dataset, reference, methods)) == 0
    process = subprocess.Popen([sys.executable, "-m", "jdr.cli"] + _bench(tiny_dataset, killed, methods, "--dask",
                                                                        "local:2"),
                               cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if killed.exists() and killed.read_text().count("\n") >= 4:
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    partial = read_results(killed)
    assert 3 <= len(partial) < 16, "the kill should land mid-run"
    assert main(_bench(tiny_dataset, killed, methods, "--dask", cluster.scheduler_address)) == 0
    assert _scores(read_results(killed)) == _scores(read_results(reference))


@pytest.mark.parametrize("extra, message", [
    (["--dask", "local:0"], "N >= 1"),
    (["--dask", "local:2", "--workers", "2"], "give one of them"),
])
def test_bad_dask_arguments_touch_nothing(tiny_dataset, tmp_path, capsys, extra, message):
    out = tmp_path / "out.csv"
    assert main(_bench(tiny_dataset, out, "bilinear")) == 0
    before = out.read_bytes()
    assert main(_bench(tiny_dataset, out, "bilinear,hql", *extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert out.read_bytes() == before
