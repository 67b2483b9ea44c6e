"""The thread policy: one function sets torch's and numba's counts, a block borrows torch's,
and a loop's cores are its share of the machine."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numba
import pytest
import torch

from arte.core.errors import ConfigError
from arte.core.threads import (
    LOOPS_ENV,
    loop_cores,
    loops_per_machine,
    machine_cores,
    set_threads,
    sharing_cores,
    torch_threads,
)


@pytest.fixture
def restore() -> object:
    before_t, before_n = torch.get_num_threads(), numba.get_num_threads()
    yield None
    torch.set_num_threads(before_t)
    numba.set_num_threads(before_n)


def test_set_threads_sets_what_it_is_given_and_leaves_the_rest(restore: object) -> None:
    set_threads(torch_threads=1, numba_threads=1)
    assert torch.get_num_threads() == 1 and numba.get_num_threads() == 1
    set_threads(torch_threads=2)
    assert torch.get_num_threads() == 2 and numba.get_num_threads() == 1
    set_threads(numba_threads=10**2)  # capped at the threads numba started with
    assert numba.get_num_threads() == min(100, numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize("bad", [0, -1, 1.5, 10**6])
def test_a_bad_count_is_refused(bad: object, restore: object) -> None:
    with pytest.raises(ConfigError, match="threads"):
        set_threads(torch_threads=bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="threads"):
        set_threads(numba_threads=bad)  # type: ignore[arg-type]


def test_torch_threads_is_put_back_after_the_block_even_on_error(restore: object) -> None:
    set_threads(torch_threads=1)
    with torch_threads(2):
        assert torch.get_num_threads() == 2
    assert torch.get_num_threads() == 1
    with pytest.raises(RuntimeError), torch_threads(2):
        raise RuntimeError("inside")
    assert torch.get_num_threads() == 1
    with torch_threads(None):
        assert torch.get_num_threads() == 1


def test_a_loop_s_cores_are_its_share_of_the_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(LOOPS_ENV, raising=False)
    cores = machine_cores()
    assert cores >= 1 and loops_per_machine() == 1 and loop_cores() == cores
    with sharing_cores(2):
        assert loops_per_machine() == 2 and loop_cores() == max(1, cores // 2)
        with sharing_cores(3):  # nested: a study inside a study's worker
            assert loops_per_machine() == 6 and loop_cores() == max(1, cores // 6)
        assert loops_per_machine() == 2
    assert LOOPS_ENV not in os.environ and loop_cores() == cores
    with pytest.raises(RuntimeError), sharing_cores(4):
        raise RuntimeError("inside")
    assert LOOPS_ENV not in os.environ
    with pytest.raises(ConfigError, match="loops"), sharing_cores(0):
        pass


@pytest.mark.parametrize("junk", ["", "two", "-3", "0"])
def test_a_bad_declaration_reads_as_one_loop(junk: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(LOOPS_ENV, junk)
    assert loops_per_machine() == 1 and loop_cores() == machine_cores()


def test_a_spawned_worker_inherits_the_declaration(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(LOOPS_ENV, raising=False)
    ctx = multiprocessing.get_context("spawn")
    with sharing_cores(2), ProcessPoolExecutor(1, mp_context=ctx) as pool:
        assert pool.submit(loops_per_machine).result() == 2
