"""A large cloud's temporaries reuse glibc's heap and numpy asks for no huge pages while
torus_core meshes it; the memory and numpy's advice are handed back afterwards
(torus_core._memory); the shared-setting counter both process settings use."""
import threading

import numpy as np
import pytest

from torus_core import _memory, mesh_torus
from torus_core._shared_setting import SharedSetting
from torus_core.datasets import clifford_torus
import torus_core.pipeline as pipeline


def _glibc_mapped_bytes():
    """Bytes glibc's malloc holds in separately mapped blocks (mallinfo2's hblkhd)."""
    libc = _memory._glibc()
    if libc is None or not hasattr(libc, "mallinfo2"):
        pytest.skip("not glibc >= 2.33 (mallinfo2), or malloc tuned through the environment")
    return libc.mallinfo2().hblkhd


def _resident_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


MB = 1 << 20


def test_inside_a_large_array_comes_from_the_heap_and_outside_it_is_mapped():
    before = _glibc_mapped_bytes()
    with _memory.large_array_memory():
        a = np.ones(64 * MB // 8)
        inside = _glibc_mapped_bytes() - before
        del a
    b = np.ones(64 * MB // 8)
    outside = _glibc_mapped_bytes() - before
    del b
    assert inside < 8 * MB  # not the 64 MB array
    assert outside >= 64 * MB  # glibc maps it again once the setting is undone


def test_the_freed_memory_goes_back_to_the_kernel_when_the_last_user_leaves():
    _glibc_mapped_bytes()  # skips where it does not apply
    with _memory.large_array_memory():
        a = np.ones(256 * MB // 8)
        del a  # freed, kept by the heap
        kept = _resident_bytes()
    after = _resident_bytes()
    assert kept - after > 200 * MB


def _hugepage_advice():
    switch = _memory._hugepage_switch()
    if switch is None:
        pytest.skip("this numpy has no huge-page switch, or NUMPY_MADVISE_HUGEPAGE is set")
    now = switch(True)
    switch(now)
    return bool(now)


def test_numpy_asks_for_no_huge_pages_inside_and_as_before_after():
    for before in (True, False):
        _memory._hugepage_switch()(before)
        try:
            with _memory.large_array_memory():
                assert _hugepage_advice() is False
            assert _hugepage_advice() is before
        finally:
            _memory._hugepage_switch()(True)


def test_numpy_advice_set_by_the_user_is_left_alone(monkeypatch):
    monkeypatch.setenv("NUMPY_MADVISE_HUGEPAGE", "1")
    assert _memory._hugepage_switch() is None


def test_malloc_tuned_by_the_user_is_left_alone(monkeypatch):
    monkeypatch.setenv("MALLOC_ARENA_MAX_", "2")
    assert _memory._glibc() is None
    monkeypatch.delenv("MALLOC_ARENA_MAX_")
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=1000000")
    assert _memory._glibc() is None


def test_mesh_torus_holds_it_only_from_the_large_cloud_size(monkeypatch):
    seen = []
    real = pipeline.run_attempts

    def spy(*args, **kwargs):
        seen.append(_memory._setting.users)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "run_attempts", spy)
    points = clifford_torus(800, seed=2)[0]
    first = mesh_torus(points)
    monkeypatch.setattr(pipeline, "LARGE_ARRAY_POINTS", 500)
    second = mesh_torus(points)
    assert seen == [0, 1]
    assert _memory._setting.users == 0
    np.testing.assert_array_equal(first.faces, second.faces)


def test_a_shared_setting_starts_once_and_is_undone_by_the_last_user():
    log = []
    setting = SharedSetting(lambda: log.append("start") or (lambda: log.append("undo")))
    entered, leave = threading.Event(), threading.Event()

    def other_user():
        with setting():
            entered.set()
            leave.wait(10)

    with setting():
        t = threading.Thread(target=other_user)
        t.start()
        assert entered.wait(10)
        with setting():  # nested in this thread, beside the other one
            assert setting.users == 3
    assert log == ["start"] and setting.users == 1  # the other thread still holds it
    leave.set()
    t.join(10)
    assert log == ["start", "undo"] and setting.users == 0


def test_a_setting_that_is_not_available_is_a_no_op_and_starts_again_next_time():
    calls = []
    setting = SharedSetting(lambda: calls.append(1))  # returns None: nothing to undo
    with setting():
        pass
    with setting():
        pass
    assert calls == [1, 1] and setting.users == 0


def test_release_freed_gives_memory_back_only_while_the_setting_holds(monkeypatch):
    before = _glibc_mapped_bytes()  # skips where it does not apply
    monkeypatch.setattr(_memory, "RELEASE_MIN_FREE", 128 * MB)  # below the 256 MB freed here
    with _memory.large_array_memory():
        a = np.ones(256 * MB // 8)
        del a
        kept = _resident_bytes()
        _memory.release_freed()
        released = _resident_bytes()
        b = np.ones(256 * MB // 8)  # the setting still holds: from the heap, not mapped
        assert _glibc_mapped_bytes() - before < 8 * MB
        del b
    assert kept - released > 200 * MB
    assert not _memory._held


def test_release_freed_keeps_a_free_heap_below_its_threshold(monkeypatch):
    """Less than RELEASE_MIN_FREE free: the pages stay for the next arrays (no faults to
    take them back); from it on they go back to the kernel."""
    _glibc_mapped_bytes()  # skips where it does not apply
    with _memory.large_array_memory():
        a = np.ones(256 * MB // 8)
        del a
        libc = _memory._held[0]
        free = _memory._free_heap_bytes(libc)
        assert free >= 256 * MB
        kept = _resident_bytes()
        monkeypatch.setattr(_memory, "RELEASE_MIN_FREE", free + 1)
        _memory.release_freed()
        still = _resident_bytes()
        monkeypatch.setattr(_memory, "RELEASE_MIN_FREE", free)
        _memory.release_freed()
        released = _resident_bytes()
    assert abs(kept - still) < 16 * MB
    assert still - released > 200 * MB


def test_off_linux_the_heap_part_is_a_no_op(monkeypatch):
    monkeypatch.setattr(_memory.sys, "platform", "win32")
    assert _memory._glibc() is None
    with _memory.large_array_memory():  # still usable: numpy's advice alone
        assert not _memory._held


_SMALL_ARRAYS_CHILD = """
import ctypes, sys
import numpy as np
from torus_core import _memory

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = _memory._Mallinfo2
if sys.argv[1] == "raise":
    _memory.keep_small_arrays()
    _memory.keep_small_arrays()  # once per process: the second call does nothing
before = libc.mallinfo2().hblkhd
a = np.ones(8 * 2 ** 20 // 8)
print(libc.mallinfo2().hblkhd - before)
"""


@pytest.mark.parametrize("how,env,mapped", [("raise", {}, False), ("no", {}, True),
                                            ("raise", {"MALLOC_PERTURB_": "0"}, True)])
def test_keep_small_arrays_serves_arrays_up_to_16_mib_from_the_heap(how, env, mapped):
    """In a fresh process glibc maps an 8 MiB array to fresh pages; after keep_small_arrays
    its heap serves it; with malloc tuned by the user nothing changes (a fresh process each:
    glibc's threshold only rises, and mallopt in other tests ends its dynamic threshold)."""
    import os
    import subprocess
    import sys

    _glibc_mapped_bytes()  # skips where it does not apply
    out = subprocess.run([sys.executable, "-c", _SMALL_ARRAYS_CHILD, how], check=True,
                         capture_output=True, text=True, env={**os.environ, **env}).stdout
    assert (int(out) >= 8 * MB) == mapped, out
