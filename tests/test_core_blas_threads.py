"""OpenBLAS is held at one thread while torus_core computes, and restored afterwards."""
import builtins
import os
import sys
import threading

import numpy as np
import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

from torus_core import _blas, mesh_torus  # noqa: E402
from torus_core.datasets import clifford_torus  # noqa: E402


def _openblas_threads():
    info = threadpoolctl.threadpool_info()
    return [i["num_threads"] for i in info if i["internal_api"] == "openblas"]


@pytest.fixture
def two_openblas_threads():
    """numpy's OpenBLAS at two threads for the test (a one-core machine would start at 1)."""
    if not _openblas_threads():
        pytest.skip("no OpenBLAS loaded (numpy built against another BLAS)")
    with threadpoolctl.ThreadpoolController().select(internal_api="openblas").limit(limits=2):
        assert set(_openblas_threads()) == {2}
        yield


def test_one_thread_inside_and_the_old_count_after(two_openblas_threads):
    with _blas.one_openblas_thread():
        assert set(_openblas_threads()) == {1}
        with _blas.one_openblas_thread():  # nested: still one, and the outer exit restores
            assert set(_openblas_threads()) == {1}
        assert set(_openblas_threads()) == {1}
    assert set(_openblas_threads()) == {2}


def test_mesh_torus_runs_with_one_thread_and_restores(two_openblas_threads, monkeypatch):
    seen = []
    real = np.linalg.eigh

    def spy(a, *args, **kwargs):  # the tangent planes' batched eigh runs inside mesh_torus
        seen.append(tuple(_openblas_threads()))
        return real(a, *args, **kwargs)

    monkeypatch.setattr(np.linalg, "eigh", spy)
    mesh_torus(clifford_torus(600, seed=1)[0])
    assert seen and all(set(s) == {1} for s in seen)
    assert set(_openblas_threads()) == {2}


def test_concurrent_users_restore_only_when_the_last_leaves(two_openblas_threads):
    """A second thread's use that ends first leaves the limit on for this thread's use."""
    with _blas.one_openblas_thread():
        done = []

        def short_user():
            with _blas.one_openblas_thread():
                done.append(_blas.one_openblas_thread.users)

        t = threading.Thread(target=short_user)
        t.start()
        t.join(10)
        assert done == [2]
        assert set(_openblas_threads()) == {1}
    assert set(_openblas_threads()) == {2}


def _blocked_threadpoolctl(monkeypatch):
    """Make ``import threadpoolctl`` fail until the returned undo is called."""
    real_import = builtins.__import__

    def no_threadpoolctl(name, *args, **kwargs):
        if name == "threadpoolctl":
            raise ImportError("no threadpoolctl")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_threadpoolctl)
    return lambda: monkeypatch.setattr(builtins, "__import__", real_import)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the direct route reads "
                    "/proc/self/maps (elsewhere threadpoolctl sets the count)")
def test_the_direct_route_finds_the_libraries_threadpoolctl_sees(two_openblas_threads):
    theirs = {os.path.realpath(i["filepath"]) for i in threadpoolctl.threadpool_info()
              if i["internal_api"] == "openblas"}
    assert {os.path.realpath(p) for p in _blas._loaded_openblas_paths()} == theirs


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the direct route reads "
                    "/proc/self/maps (elsewhere threadpoolctl sets the count)")
def test_the_direct_route_limits_without_threadpoolctl(two_openblas_threads, monkeypatch):
    undo_block = _blocked_threadpoolctl(monkeypatch)
    with _blas.one_openblas_thread():
        undo_block()  # only the setting had to do without it; the check uses it
        assert set(_openblas_threads()) == {1}
    assert set(_openblas_threads()) == {2}


@pytest.fixture
def no_direct_route(monkeypatch):
    """The direct route declines, as for an OpenBLAS built on OpenMP."""
    def unhandled():
        raise _blas._Unhandled("an OpenMP build")

    monkeypatch.setattr(_blas, "_limit_directly", unhandled)


def test_where_the_direct_route_cannot_threadpoolctl_limits(two_openblas_threads,
                                                            no_direct_route):
    with _blas.one_openblas_thread():
        assert set(_openblas_threads()) == {1}
    assert set(_openblas_threads()) == {2}


def test_without_either_route_it_is_a_no_op(two_openblas_threads, no_direct_route, monkeypatch):
    undo_block = _blocked_threadpoolctl(monkeypatch)
    with _blas.one_openblas_thread():
        undo_block()
        assert set(_openblas_threads()) == {2}
    assert set(_openblas_threads()) == {2}
