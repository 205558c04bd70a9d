"""Where numba finds no place for its disk cache (a read-only install), the package still
imports and runs, compiling in memory, with one warning instead of numba's error."""

from __future__ import annotations

import subprocess
import sys

import pytest

SCRIPT = """
import warnings
from numba.core import caching
impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # renamed in numba 0.68.1
impl._locator_classes = []  # no locator: what a read-only install leaves numba
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import wmr_gym
    m = wmr_gym.rollout(wmr_gym.get_scenario("circle", duration=0.2), "pid", wmr_gym.PIDGains.paper().to_array())
messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
print(len(messages), "numba cannot cache" in messages[0], float(m["energy"][0]) > 0)
"""


@pytest.mark.slow
def test_no_cache_locator_falls_back_to_compiling_in_memory_with_one_warning():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["1", "True", "True"]
