"""torch runs on one thread in these tests."""

from tests._fixtures import _one_thread  # noqa: F401  (an autouse fixture)
