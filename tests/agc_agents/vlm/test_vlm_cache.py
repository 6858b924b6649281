"""The SQLite reply cache: record, replay bit for bit, clear misses, answers only, nothing
secret, a broken file named."""

import sqlite3
import threading

import numpy as np
import pytest
import vlm_synth

from agc_agents.vlm import (
    MAX_REPLY_CHARS,
    CachedClient,
    CacheError,
    LiteLLMClient,
    NoJSON,
    OfflineVLM,
    VLMReply,
    prompts,
)
from agc_agents.vlm.server import serve
from agc_agents.vlm.testing import EXPECTED_KIND, FaultServer, closed_port_url


@pytest.fixture(scope="module")
def url():
    srv = serve("127.0.0.1", 0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}/v1"
    srv.shutdown()
    srv.server_close()


SCENE = vlm_synth.town(seed=5, px_per_m=6.0, target_color="green")
P = prompts.locate("the green truck", (1280, 960))


def _fields(r):
    return (
        r.task,
        r.parsed,
        r.raw,
        r.prompt_tokens,
        r.completion_tokens,
        r.cost_usd,
        None if r.error is None else (r.error.kind, str(r.error), r.error.raw),
    )


def test_record_then_replay_identical(tmp_path, url):
    path = tmp_path / "c" / "vlm.sqlite"
    live = LiteLLMClient("openai/agc-offline", api_base=url, retries=0)
    rec = CachedClient(live, path, "rw")
    first = rec.query("locate", P, [SCENE.image])
    again = rec.query("locate", P, [SCENE.image])
    assert first.ok and not first.cached and again.cached and again.latency_s == 0.0
    assert _fields(first) == _fields(again)
    assert again.extra["latency_s_original"] == pytest.approx(first.latency_s)
    # Replay with a fresh client on another port (api_base is not part of the key).
    other = LiteLLMClient("openai/agc-offline", api_base="http://127.0.0.1:9/v1")
    replay = CachedClient(other, path, "replay")
    r = replay.query("locate", P, [SCENE.image])
    assert r.cached and _fields(r) == _fields(first)
    assert len(replay) == 1


def test_replay_miss_is_a_clear_error(tmp_path):
    replay = CachedClient(OfflineVLM(), tmp_path / "empty.sqlite", "replay")
    r = replay.query("locate", P, [SCENE.image])
    assert not r.ok and r.error.kind == "replay_miss"
    msg = str(r.error)
    assert "no stored reply" in msg and "mode='rw'" in msg and "locate" in msg


def test_key_covers_images_prompt_and_params(tmp_path):
    a = LiteLLMClient("openai/m", temperature=0.1)
    b = LiteLLMClient("openai/m", temperature=0.7)
    ca, cb = CachedClient(a, tmp_path / "k.sqlite"), CachedClient(b, tmp_path / "k.sqlite")
    img = SCENE.image
    k = ca.key("locate", P, [img])
    assert k == ca.key("locate", P, [img.copy()])
    assert k != cb.key("locate", P, [img])
    assert k != ca.key("locate", P + " ", [img])
    flipped = img.copy()
    flipped[0, 0, 0] ^= 1
    assert k != ca.key("locate", P, [flipped])
    assert k != ca.key("locate", P, [img.reshape(960, 1280 * 3)])  # same bytes, other shape


def test_unusable_answers_are_stored_and_served(tmp_path):
    bad = LiteLLMClient("openai/m", mock_response="no json here", retries=0)
    c = CachedClient(bad, tmp_path / "f.sqlite", "rw")
    r1 = c.query("locate_planar", P, [SCENE.image])
    r2 = c.query("locate_planar", P, [SCENE.image])
    assert r1.error.kind == "no_json" and r2.cached and r2.error.kind == "no_json"
    assert r2.error.raw == "no json here"


@pytest.mark.parametrize("fault", ["auth", "not_found", "bad_request", "server_error", "huge"])
def test_failures_are_never_stored(tmp_path, fault):
    """A run against a broken key / server leaves nothing that a later run would replay."""
    path = tmp_path / "t.sqlite"
    with FaultServer(fault) as broken:
        rw = CachedClient(LiteLLMClient("openai/m", api_base=broken.url, retries=0), path)
        assert rw.query("locate_planar", P, [SCENE.image]).error.kind == EXPECTED_KIND[fault]
        assert len(rw) == 0
    replay = CachedClient(OfflineVLM(), path, "replay").query("locate_planar", P, [SCENE.image])
    assert replay.error.kind == "replay_miss"
    with FaultServer("ok") as working:
        live = LiteLLMClient("openai/m", api_base=working.url, retries=0)
        again = CachedClient(live, path).query("locate_planar", P, [SCENE.image])
    assert again.ok and not again.cached  # asked the working server, not the old failure


def test_unreachable_is_not_stored(tmp_path):
    dead = LiteLLMClient("openai/m", api_base=closed_port_url(), retries=0, timeout=2)
    rw = CachedClient(dead, tmp_path / "u.sqlite", "rw")
    assert rw.query("locate_planar", P, [SCENE.image]).error.kind == "unreachable"
    assert not rw.query("locate_planar", P, [SCENE.image]).cached and len(rw) == 0


def test_echoed_secrets_are_scrubbed_before_storing(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-echoed-secret-0123456789")

    class Echo:  # hands the key back in its text, as an echoing server does
        model = "echo"

        def query(self, task, prompt, images, seed=None):
            raw = "auth: Bearer sk-echoed-secret-0123456789 and key=sk-echoed-secret-0123456789"
            return VLMReply(task, raw=raw, error=NoJSON(f"no JSON in {raw}", raw))

    c = CachedClient(Echo(), tmp_path / "e.sqlite")
    c.query("locate_planar", P, [SCENE.image])
    with sqlite3.connect(tmp_path / "e.sqlite") as db:
        dump = "\n".join(db.iterdump())
    assert "sk-echoed" not in dump and "<OPENAI_API_KEY>" in dump
    served = c.query("locate_planar", P, [SCENE.image])
    assert served.cached and "sk-echoed" not in served.raw + str(served.error)


def test_oversized_replies_are_not_stored(tmp_path):
    huge = "x" * (MAX_REPLY_CHARS + 1)

    class Huge:
        model = "huge"

        def query(self, task, prompt, images, seed=None):
            return VLMReply(task, raw=huge, error=NoJSON("none", huge))

    c = CachedClient(Huge(), tmp_path / "h.sqlite")
    c.query("locate_planar", P, [SCENE.image])
    assert len(c) == 0


def test_a_corrupt_cache_names_its_file(tmp_path):
    bad = tmp_path / "corrupt.sqlite"
    bad.write_bytes(b"this is not a database at all" * 100)
    with pytest.raises(CacheError, match="corrupt.sqlite") as e:
        CachedClient(OfflineVLM(), bad, "rw")
    assert e.value.path == str(bad)
    wrong = tmp_path / "other.sqlite"
    with sqlite3.connect(wrong) as db:
        db.execute("CREATE TABLE replies (key TEXT, something TEXT)")
    with pytest.raises(CacheError, match="other.sqlite.*columns"):
        CachedClient(OfflineVLM(), wrong, "replay")


def test_a_cache_broken_mid_run_raises_on_the_next_query(tmp_path):
    path = tmp_path / "mid.sqlite"
    c = CachedClient(OfflineVLM(), path, "rw")
    assert c.query("locate_planar", P, [SCENE.image]).ok
    c.close()
    for suffix in ("", "-wal", "-shm"):
        f = tmp_path / f"mid.sqlite{suffix}"
        if f.exists():
            f.write_bytes(b"\0garbage" * 512)
    with pytest.raises(CacheError, match="mid.sqlite"):
        c.query("locate_planar", P, [SCENE.image])


def test_cache_error_survives_pickling():
    import pickle

    e = pickle.loads(pickle.dumps(CacheError("/x/c.sqlite", "broken")))
    assert isinstance(e, CacheError) and e.path == "/x/c.sqlite" and "broken" in str(e)


def test_nothing_secret_is_stored(tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-secret-value-123")
    c = CachedClient(
        LiteLLMClient(
            "openai/m", api_base="http://user:pw@127.0.0.1:9/v1", mock_response='{"point": [1, 2]}'
        ),
        tmp_path / "s.sqlite",
    )
    assert c.query("locate_planar", P, [SCENE.image]).ok
    with sqlite3.connect(tmp_path / "s.sqlite") as db:
        dump = "\n".join(db.iterdump())
    assert "sk-secret" not in dump and "pw@" not in dump and "127.0.0.1:9" not in dump


def test_threads_share_one_file(tmp_path):
    c = CachedClient(OfflineVLM(), tmp_path / "p.sqlite", "rw")
    imgs = [vlm_synth.town(seed=s, px_per_m=5.0).image for s in range(4)]
    errors = []

    def work(i):
        try:
            for img in imgs:
                c.query("locate_planar", prompts.locate_planar(None, (1280, 960)), [img])
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    ts = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors and len(c) == 4


def test_off_mode_passes_through_and_bad_mode_rejected(tmp_path):
    off = CachedClient(OfflineVLM(), tmp_path / "off.sqlite", "off")
    assert not off.query("locate", P, [SCENE.image]).cached
    assert not (tmp_path / "off.sqlite").exists()
    with pytest.raises(ValueError):
        CachedClient(OfflineVLM(), tmp_path / "x.sqlite", "read")
    assert np.all(SCENE.image >= 0)


def test_offline_config_is_part_of_the_key(tmp_path):
    from agc_agents.vlm import OfflineConfig, RecordingClient

    a = CachedClient(OfflineVLM(), tmp_path / "o.sqlite")
    b = CachedClient(OfflineVLM(OfflineConfig(plan_width=128)), tmp_path / "o.sqlite")
    c = CachedClient(RecordingClient(OfflineVLM()), tmp_path / "o.sqlite")
    img = SCENE.image
    assert a.key("locate", P, [img]) != b.key("locate", P, [img])
    assert a.key("locate", P, [img]) == c.key("locate", P, [img])
