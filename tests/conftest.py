"""Session-wide test setup."""

import asyncio
import contextlib
import inspect
import os
import sys

import pytest


@pytest.fixture(autouse=True, scope="session")
def _close_litellm_http_clients():
    """Close the HTTP clients litellm caches per api_base at the end of the run: each test
    server is gone by then, and the kept-alive sockets would otherwise be collected
    unclosed at interpreter exit (a ResourceWarning per server)."""
    yield
    litellm = sys.modules.get("litellm")
    if litellm is None:
        return
    cache = litellm.in_memory_llm_clients_cache
    for client in list(cache.cache_dict.values()):
        close = getattr(client, "close", None)
        if callable(close):
            with contextlib.suppress(Exception):
                done = close()
                if inspect.isawaitable(done):  # an async client's close
                    asyncio.run(done)
    cache.flush_cache()


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_the_sessions_temp_dir(tmp_path_factory):
    """stable-baselines3's learn() makes a log folder per call (``/tmp/SB3-<time>``,
    left behind) unless ``SB3_LOGDIR`` names one: the session's temporary directory."""
    folder = tmp_path_factory.mktemp("sb3-logs")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", os.fspath(folder))
        yield
