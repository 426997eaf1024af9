"""jdr.cluster: the --dask grammar, the checks at connect time, and the persistent child of a task."""

import os
import socket

import pytest

from jdr import cluster as _cluster
from jdr.cluster import ChildDied, ChildTimeout, call_in_child, parse_dask
from jdr.errors import JdrInputError

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed (pip install -e '.[dask]')")


def test_parse_dask():
    assert parse_dask("local:3") == ("local", 3)
    assert parse_dask("10.0.0.5:8786") == ("address", "tcp://10.0.0.5:8786")
    assert parse_dask("tls://scheduler:8786") == ("address", "tls://scheduler:8786")
    for bad, message in (("local:0", "N >= 1"), ("local:two", "number"), ("", "--dask wants"),
                         ("a b", "--dask wants")):
        with pytest.raises(JdrInputError, match=message):
            parse_dask(bad)


@pytest.fixture
def cluster(dask_cluster):
    return dask_cluster


def test_connect_checks_and_shares_the_cores(cluster, tmp_path):
    with _cluster.connect(cluster.scheduler_address, root=tmp_path, write=True) as workers:
        assert len(workers) == 2
        # two workers of one thread on this host: each child gets half its cores
        assert set(workers.threads.values()) == {max(1, (os.cpu_count() or 1) // 2)}
    assert not list(tmp_path.iterdir()), "the probe file is removed"


def test_a_worker_with_other_code_is_refused(cluster, tmp_path, monkeypatch):
    monkeypatch.setattr(_cluster, "source_digest", lambda: "0123456789abcdef")  # this client's code "differs"
    with pytest.raises(JdrInputError, match=r"runs jdr .* \(source [0-9a-f]{16}\), this client .* 0123456789abcdef"):
        with _cluster.connect(cluster.scheduler_address, root=tmp_path):
            pass


def test_a_worker_without_a_needed_module_is_refused(cluster, tmp_path):
    with pytest.raises(JdrInputError, match="has no no_such_module_jdr"):
        with _cluster.connect(cluster.scheduler_address, root=tmp_path, needs=("no_such_module_jdr",)):
            pass


def test_a_worker_that_cannot_see_the_folder_is_refused(tmp_path):
    facts = {"tcp://w:1": _cluster._worker_facts(str(tmp_path / "elsewhere"), ".jdr-probe-x", ())}
    assert not facts["tcp://w:1"]["sees"]
    with pytest.raises(JdrInputError, match="cannot see .* must be shared"):
        _cluster._check_workers("tcp://s:1", facts, tmp_path, write=False)
    (tmp_path / ".jdr-probe-x").write_text(".jdr-probe-x")
    facts = {"tcp://w:1": _cluster._worker_facts(str(tmp_path), ".jdr-probe-x", ())}
    assert facts["tcp://w:1"]["sees"] and facts["tcp://w:1"]["writable"]
    _cluster._check_workers("tcp://s:1", facts, tmp_path, write=True)


def test_an_unreachable_scheduler_is_one_error(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(JdrInputError, match=f"no Dask scheduler answers at tcp://127.0.0.1:{port}"):
        with _cluster.connect(f"127.0.0.1:{port}", root=tmp_path):
            pass
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("value", ["soon", "0", "-1", "inf"])
def test_a_connect_time_that_is_no_number_of_seconds_is_one_error(tmp_path, monkeypatch, value):
    monkeypatch.setenv("JDR_DASK_CONNECT_S", value)
    with pytest.raises(JdrInputError, match=f"JDR_DASK_CONNECT_S='{value}': want seconds > 0"):
        with _cluster.connect("127.0.0.1:9", root=tmp_path):
            pass
    assert not list(tmp_path.iterdir())


def test_the_child_keeps_state_and_contains_failures():
    first = call_in_child("os:readlink", "/proc/self", threads=1)
    assert call_in_child("os:readlink", "/proc/self", threads=1) == first, "one persistent child per thread"
    assert call_in_child("os:readlink", "/proc/self", threads=1) != str(os.getpid())
    with pytest.raises(ValueError, match="math domain error"):
        call_in_child("math:log", 0, threads=1)
    assert call_in_child("os:readlink", "/proc/self", threads=1) == first, "an exception does not cost the child"
    with pytest.raises(ChildDied, match="exit code 7"):
        call_in_child("os:_exit", 7, threads=1)
    replaced = call_in_child("os:readlink", "/proc/self", threads=1)
    assert replaced != first
    with pytest.raises(ChildTimeout, match="0.5 s"):
        call_in_child("time:sleep", 30, threads=1, timeout=0.5)
    assert call_in_child("os:readlink", "/proc/self", threads=1) != replaced
    assert call_in_child("os:getenv", "JDR_CHILD_THREADS", threads=3) == "3"
    # OpenCV's threads too (a render child's warps, a bench child before its dataset opens): its share, not the host's
    assert call_in_child("builtins:eval", "__import__('cv2').getNumThreads()", threads=1) == 1


def test_a_task_checks_its_worker_code_too(cluster):
    """A worker that joined after the connect-time check is checked by its first task."""
    with distributed.Client(cluster) as client:
        stale = client.submit(_cluster.task_threads, {"threads": {}, "source": "0123456789abcdef"}, pure=False)
        with pytest.raises(JdrInputError, match="runs jdr source [0-9a-f]{16}, the client 0123456789abcdef"):
            stale.result()
        same = client.submit(_cluster.task_threads, {"threads": {}, "source": _cluster.source_digest()}, pure=False)
        assert same.result() >= 1
