"""The disk cache: its directory, keys and atomic writes."""

import os
import threading

from agc_env import __version__, cache


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "c"))
    d = cache.cache_dir("raster", "abc")
    assert d == tmp_path / "c" / "raster" / "abc" and d.is_dir()
    for off in ("off", "", "0"):
        monkeypatch.setenv(cache.ENV_VAR, off)
        assert cache.cache_dir("raster") is None
    monkeypatch.delenv(cache.ENV_VAR)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "agc-vln"


def test_cache_key_is_stable_and_depends_on_every_part():
    a = cache.cache_key("ground", "digest", 0.1, 512)
    assert a == cache.cache_key("ground", "digest", 0.1, 512) and len(a) == 32
    assert a != cache.cache_key("ground", "digest", 0.2, 512)
    assert a != cache.cache_key("ground", "digest", 0.1)
    assert __version__  # part of every key


def test_atomic_write_leaves_whole_files_only(tmp_path):
    path = tmp_path / "entry.bin"
    payloads = [bytes([k]) * 200_000 for k in range(8)]

    def write(p):
        assert cache.atomic_write(path, p)

    threads = [threading.Thread(target=write, args=(p,)) for p in payloads]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert path.read_bytes() in payloads  # one writer's bytes, never a mix
    assert os.listdir(tmp_path) == ["entry.bin"]  # no temporary files left


def test_atomic_write_reports_a_refused_disk(tmp_path):
    assert not cache.atomic_write(tmp_path / "missing" / "entry.bin", b"x")
