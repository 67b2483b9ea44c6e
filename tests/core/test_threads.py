"""The thread policy: one function sets torch's and numba's counts, a block borrows torch's."""

from __future__ import annotations

import numba
import pytest
import torch

from arte.core.errors import ConfigError
from arte.core.threads import set_threads, torch_threads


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
