from __future__ import annotations

from tests._fixtures import _one_thread  # noqa: F401  (an autouse fixture)
