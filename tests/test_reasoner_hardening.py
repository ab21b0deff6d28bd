"""Issue 11, "Cache and LLM": run-time health and quarantine in the program cache, the LLM circuit breaker,
bounded feedback, interruptible LLM waits, and a cache folder that cannot be written."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import diskcache
import pytest

from grid import Grid
from mission.descriptions import parse_description
from reasoner import LLMError, ProgramCache, Reasoner, Sandbox, SandboxConfig, synthesize
from reasoner.cache import (QUARANTINE_LOST_FRACTION, QUARANTINE_MIN_FRAMES, CacheEntry, CacheWarning, ProgramHealth,
                            ProgramRun)
from reasoner.llm import Completion, LLMRequest, Message
from reasoner.openai_client import OpenAIClient, OpenAIConfig
from reasoner.prompts import FEEDBACK_CODE_CHARS, FEEDBACK_ERROR_CHARS, FEEDBACK_ROUNDS
from reasoner.scripted_client import ScriptedLLM
from tests.reasoner_helpers import REGISTRY, LoopbackChatServer, reasoner

TOOLS = sorted(REGISTRY.tools)
GOOD = synthesize(parse_description("a red SUV"), TOOLS).code
#: Passes validation and the trial run (a 64-pixel frame), fails on every real frame.
FAILS_AT_RUN_TIME = '''def find_eoi(frame, query):
    if frame.rgb.shape[1] > 100:
        raise ValueError("frames wider than 100 pixels are not handled")
    return []
'''
ROOT = Path(__file__).resolve().parent.parent
NOBODY = 65534


def fenced(code: str) -> str:
    return f"```python\n{code}```"


def mission(r: Reasoner, frames: list, descriptions=(("e", "a red SUV"),)) -> Grid:
    """One mission's GRiD part: programs from the reasoner, every frame processed, then closed (which records
    the programs' health)."""
    with Grid.for_descriptions(list(descriptions), r, Sandbox(config=SandboxConfig(isolation="none"))) as grid:
        for f in frames:
            grid.process(f)
    return grid


@pytest.fixture(scope="module")
def frames(real_frame) -> list:
    return [replace(real_frame, index=k, t=0.5 * k) for k in range(QUARANTINE_MIN_FRAMES)]


# ------------------------------------------------------------------------------ health and quarantine

def test_a_program_failing_at_run_time_is_quarantined_and_regenerated(sandbox: Sandbox, frames, tmp_path: Path,
                                                                      caplog) -> None:
    cache = ProgramCache(tmp_path)
    first = reasoner(sandbox, ScriptedLLM([fenced(FAILS_AT_RUN_TIME)], model_id="m"), cache)
    grid = mission(first, frames)
    e = grid.eois["e"]
    assert e.record.source == "llm" and e.failed is not None and e.failed.kind == "runtime"
    entry = cache.get(e.record.key)
    h = entry.health
    assert (h.missions, h.frames, h.ran, h.failures, h.lost) == (1, len(frames), 1, {"runtime": 1}, len(frames))
    assert h.quarantined and "wider than 100 pixels" in h.last_error

    llm = ScriptedLLM([fenced(GOOD)], model_id="m")
    with caplog.at_level(logging.WARNING, "neusis.reasoner"):
        again = reasoner(sandbox, llm, cache).program_for("a blue sedan")
    assert again.source == "llm" and again.program.code == GOOD  # asked, not served from the cache
    assert again.attempts[0].source == "cache" and again.attempts[0].error.startswith(f"quarantined: it lost {len(frames)} of {len(frames)}")
    assert any("quarantined" in r.getMessage() and "regenerating" in r.getMessage() for r in caplog.records)
    sent = llm.calls[0].messages  # the LLM is told what went wrong with its program
    assert sent[-2].role == "assistant" and "wider than 100 pixels" in sent[-2].content
    assert sent[-1].role == "user" and "failed at run time" in sent[-1].content
    fresh = cache.get(again.key)
    assert fresh.code == GOOD and fresh.health == ProgramHealth()  # a new program, a new record


def test_the_same_program_again_is_not_accepted_in_place_of_the_quarantined_one(sandbox: Sandbox, frames,
                                                                                tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    mission(reasoner(sandbox, ScriptedLLM([fenced(FAILS_AT_RUN_TIME)]), cache), frames)
    llm = ScriptedLLM([fenced(FAILS_AT_RUN_TIME), fenced(GOOD)])
    rec = reasoner(sandbox, llm, cache).program_for("a red SUV")
    assert [a.source for a in rec.attempts] == ["cache", "llm", "llm"] and rec.program.code == GOOD
    assert "the program that was quarantined" in rec.attempts[1].error


def test_a_healthy_program_keeps_its_place_and_its_record(sandbox: Sandbox, frames, tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    grid = mission(reasoner(sandbox, ScriptedLLM([fenced(GOOD)]), cache), frames,
                   [("e1", "a red SUV"), ("e2", "a blue sedan")])  # one shape: one program for both EOIs
    key = grid.eois["e1"].record.key
    assert grid.eois["e2"].record.key == key
    h = cache.get(key).health
    assert (h.missions, h.frames, h.ran, h.failed, h.lost, h.quarantined) == (1, 6, 6, 0, 0, False)
    assert reasoner(sandbox, ScriptedLLM([]), cache).program_for("a red SUV").source == "cache"


def test_health_is_recorded_only_for_the_program_the_entry_holds(tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    entry = CacheEntry("k", "c0 & t0", "a red SUV", GOOD, "find_eoi", "m", "p", "a", "llm", 1)
    cache.put(entry)
    assert cache.record_health("k", [ProgramRun("k", "another-program", 5, 5, {"timeout": 5})]) is None
    assert cache.get("k").health == ProgramHealth()
    assert cache.record_health("gone", [ProgramRun("gone", entry.digest, 5, 5)]) is None


@pytest.mark.parametrize("frames, ran, failures, quarantined", [
    (QUARANTINE_MIN_FRAMES - 1, 1, {"timeout": 1}, False),  # too few frames to say
    (10, 10, {"timeout": int(10 * QUARANTINE_LOST_FRACTION)}, False),  # half is not most
    (10, 10, {"timeout": int(10 * QUARANTINE_LOST_FRACTION) + 1}, True),
    (10, 4, {"memory": 1}, True),  # failed on frame 4, replaced for the 6 others: 7 of 10 lost
    (10, 0, {"validation": 1}, True),  # did not even load
    (10, 8, {"runtime": 1}, False),
])
def test_quarantine_threshold(frames: int, ran: int, failures: dict, quarantined: bool) -> None:
    h = ProgramHealth().add([ProgramRun("k", "d", frames, ran, failures)])
    assert h.quarantined is quarantined
    assert ProgramHealth().add([ProgramRun("k", "d", 100, 100)]).add(
        [ProgramRun("k", "d", 10, 1, {"timeout": 1})]).quarantined is False  # over all its missions: 10 of 110


def test_entries_written_before_health_load_and_list(tmp_path: Path, capsys) -> None:
    from neusis.cli import main

    old = {"format": "neusis-program/1", "key": "abc123", "template": "c0 & t0", "description": "a red SUV",
           "code": GOOD, "entry": "find_eoi", "model": "m", "prompt_version": "p", "api_hash": "a",
           "source": "llm", "attempts": 1, "status": "valid", "created": "2024-01-01T00:00:00Z"}
    with diskcache.Cache(str(tmp_path / "programs")) as raw:
        raw.set("abc123", json.dumps(old))
    cache = ProgramCache(tmp_path)
    assert cache.get("abc123").health == ProgramHealth()
    cache.record_health("abc123", [ProgramRun("abc123", cache.get("abc123").digest, 4, 1, {"timeout": 1})])
    cache.close()
    assert main(["cache", "--cache-dir", str(tmp_path), "list"]) == 0
    out = capsys.readouterr().out
    assert "[4 frames, 1 failed (timeout:1), lost 4, QUARANTINED]" in out and "1 quarantined" in out
    assert main(["cache", "--cache-dir", str(tmp_path), "show", "abc"]) == 0
    assert "# health: 4 frames, 1 failed (timeout:1), lost 4, QUARANTINED\n" in capsys.readouterr().out


# ------------------------------------------------------------------------------------ circuit breaker

class SilentServer:
    """Accepts connections and never answers; counts the requests it was sent."""

    def __init__(self) -> None:
        self._sock = socket.socket()
        self._sock.bind(("127.0.0.1", 0))
        self._sock.listen(32)
        self.url = f"http://127.0.0.1:{self._sock.getsockname()[1]}/v1"
        self.requests = 0
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            self._conns.append(conn)
            threading.Thread(target=self._drain, args=(conn,), daemon=True).start()

    def _drain(self, conn: socket.socket) -> None:
        while True:
            try:
                data = conn.recv(1 << 16)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                self.requests += data.count(b"POST /")

    def close(self) -> None:
        self._sock.close()
        for c in self._conns:
            c.close()


@pytest.fixture()
def silent() -> Iterator[SilentServer]:
    s = SilentServer()
    yield s
    s.close()


def openai_client(url: str, timeout_s: float = 0.3, max_retries: int = 1) -> OpenAIClient:
    return OpenAIClient(OpenAIConfig(model="coder", base_url=url, api_key="k", timeout_s=timeout_s,
                                     max_retries=max_retries, retry_backoff_s=0.01))


FOUR = [("e1", "a red SUV"), ("e2", "a blue sedan"), ("e3", "a car that is not white"), ("e4", "a blue or green sedan")]


def test_a_server_that_never_answers_is_asked_once_per_mission(silent: SilentServer, sandbox: Sandbox,
                                                                caplog) -> None:
    r = reasoner(sandbox, openai_client(silent.url, timeout_s=1.0, max_retries=1))
    t0 = time.perf_counter()
    with caplog.at_level(logging.WARNING, "neusis.reasoner"):
        records = r.programs_for(FOUR)
    elapsed = time.perf_counter() - t0
    assert {rec.source for rec in records.values()} == {"synthesizer-fallback"}
    assert silent.requests == 2  # one request and its one retry; before: 2 per EOI, 8
    assert elapsed < 5.0, elapsed  # 2 x 1 s of waiting, and slack for a loaded machine; before: 4 x 2 x 1 s
    warned = [rec.getMessage() for rec in caplog.records if rec.levelno >= logging.WARNING]
    assert len(warned) == 1 and "not asking it again in this mission" in warned[0], warned
    assert r.llm_failure is not None and r.llm_failure.kind == "timeout"
    later = records["e3"].attempts
    assert [a.source for a in later] == ["llm", "synthesizer"] and "not asked" in later[0].error


class Counting:
    """Counts the requests that reach a client."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0

    @property
    def model_id(self) -> str:
        return self.inner.model_id

    def complete(self, request: LLMRequest) -> Completion:
        self.calls += 1
        return self.inner.complete(request)


def test_a_server_that_refuses_is_asked_once_per_mission(sandbox: Sandbox) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    llm = Counting(openai_client(f"http://127.0.0.1:{port}/v1", max_retries=0))
    records = reasoner(sandbox, llm).programs_for(FOUR)
    assert llm.calls == 1 and {rec.source for rec in records.values()} == {"synthesizer-fallback"}
    assert "llm connection" in records["e1"].attempts[0].error


def test_one_conversation_per_shape_and_mission_without_a_cache(sandbox: Sandbox) -> None:
    llm = ScriptedLLM([fenced(GOOD)] * 4)
    records = reasoner(sandbox, llm).programs_for([("e1", "a red SUV"), ("e2", "a blue sedan"), ("e3", "a green sedan")])
    assert len(llm.calls) == 1  # all three are `c0 & t0`
    assert records["e2"].program.code == records["e1"].program.code and records["e2"].description.text == "a blue sedan"
    assert records["e2"].attempts == ()


def test_a_bad_reply_does_not_stop_the_llm_for_other_shapes(sandbox: Sandbox) -> None:
    llm = ScriptedLLM([LLMError("bad_response", "empty content"), fenced(synthesize(
        parse_description("a car that is not white"), TOOLS).code)])
    records = reasoner(sandbox, llm).programs_for([("e1", "a red SUV"), ("e2", "a car that is not white")])
    assert records["e1"].source == "synthesizer-fallback" and records["e2"].source == "llm"


# ------------------------------------------------------------------------------------ bounded feedback

class HugeReplyServer(LoopbackChatServer):
    """Answers every chat request with the same (huge) reply; records each request body's size."""

    def __init__(self, content: str) -> None:
        self.sizes: list[int] = []
        self.body = json.dumps({"id": "x", "object": "chat.completion", "created": 0, "model": "coder",
                                "choices": [{"index": 0, "finish_reason": "stop",
                                             "message": {"role": "assistant", "content": content}}]}).encode()
        super().__init__()

    def answer(self, request_bytes: int) -> tuple[int, dict[str, str], bytes]:
        self.sizes.append(request_bytes)
        return 200, {}, self.body


def test_a_huge_reply_is_not_sent_back_whole(sandbox: Sandbox) -> None:
    huge = "```python\n" + "x = 1\n" * 1_000_000 + "```"  # 6 MB
    server = HugeReplyServer(huge)
    try:
        rec = reasoner(sandbox, openai_client(server.url, timeout_s=10), max_attempts=3).program_for("a red SUV")
    finally:
        server.close()
    assert rec.source == "synthesizer-fallback" and len(server.sizes) == 3
    first = server.sizes[0]
    bound = first + FEEDBACK_ROUNDS * 2 * (FEEDBACK_CODE_CHARS + FEEDBACK_ERROR_CHARS)  # JSON may escape some
    assert max(server.sizes) < bound, server.sizes  # before: 6 KB -> 6 MB -> 12 MB
    assert all(len(a.code or "") <= FEEDBACK_CODE_CHARS + 100 for a in rec.attempts)


def test_the_conversation_keeps_only_its_last_rounds(sandbox: Sandbox) -> None:
    llm = ScriptedLLM([fenced("import os\n")] * 8)
    reasoner(sandbox, llm, max_attempts=8).program_for("a red SUV")
    lengths = [len(c.messages) for c in llm.calls]
    assert lengths == [min(2 + 2 * n, 2 + 2 * FEEDBACK_ROUNDS) for n in range(8)]
    assert [m.role for m in llm.calls[-1].messages][:2] == ["system", "user"]


# ------------------------------------------------------------------------------ interruptible waits

#: The mission runner's way (neusis/runner.py): the first SIGTERM only asks to stop, and a pending stop
#: is turned into a KeyboardInterrupt in the main thread from elsewhere; `_thread.interrupt_main` does
#: that the way a helper thread can, which does not break a blocking call by itself.
_WAITER = r'''
import _thread, signal, sys, threading
from reasoner.llm import LLMRequest, Message
from reasoner.openai_client import OpenAIClient, OpenAIConfig

signal.signal(signal.SIGTERM, lambda *a: threading.Timer(0.2, _thread.interrupt_main).start())
client = OpenAIClient(OpenAIConfig(model="coder", base_url=sys.argv[1], api_key="k", timeout_s=20, max_retries=2,
                                   retry_backoff_s=1.0))
print("asking", flush=True)
try:
    client.complete(LLMRequest([Message("user", "write a program")]))
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(130)
print("answered", flush=True)
'''


#: From the stop signal to the process's exit, at most: well under a second on an idle machine, over 2 s seen
#: on a loaded one; without the interruptible waits, the HTTP read's 20 s or the 30 s Retry-After.
STOP_WITHIN_S = 6.0


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default, so that Python installs KeyboardInterrupt for it.
    A shell's background job (`pytest ... &` in a script) inherits SIGINT ignored, and then Python leaves it
    ignored: `interrupt_main` does nothing and a SIGINT is dropped, as for any process started that way."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _stop_when_asked(cmd: list[str], asked, sig: int, limit_s: float = 10.0) -> tuple[int, float, str]:
    """Run `cmd` (with SIGINT at its default, whatever this process inherited), send `sig` once `asked()` is
    true, and return its exit code, the seconds it took to exit after the signal, and its stderr."""
    proc = subprocess.Popen(cmd, cwd=ROOT, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 30
        while not asked() and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        assert asked(), "the request never reached the server"
        time.sleep(0.3)
        t0 = time.monotonic()
        proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=limit_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            return -999, time.monotonic() - t0, err
        return proc.returncode, time.monotonic() - t0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.slow  # a Python process that imports the reasoner: seconds
def test_a_stop_gets_through_while_waiting_for_a_reply(silent: SilentServer) -> None:
    rc, seconds, err = _stop_when_asked([sys.executable, "-c", _WAITER, silent.url], lambda: silent.requests >= 1,
                                        signal.SIGTERM)
    assert rc == 130 and seconds < STOP_WITHIN_S, (rc, seconds, err)  # before: the HTTP read's 20 s, then the retries


class RateLimited(LoopbackChatServer):
    """Answers 429 with a long Retry-After: the client sleeps before trying again."""

    def __init__(self) -> None:
        self.requests = 0
        super().__init__()

    def answer(self, request_bytes: int) -> tuple[int, dict[str, str], bytes]:
        self.requests += 1
        return 429, {"Retry-After": "30"}, b'{"error": {"message": "slow down"}}'


@pytest.mark.slow  # a Python process that imports the reasoner: seconds
def test_a_stop_gets_through_a_retry_back_off() -> None:
    server = RateLimited()
    try:
        rc, seconds, err = _stop_when_asked([sys.executable, "-c", _WAITER, server.url], lambda: server.requests >= 1,
                                            signal.SIGTERM)
    finally:
        server.close()
    assert rc == 130 and seconds < STOP_WITHIN_S, (rc, seconds, err)  # before: the whole 30 s Retry-After


TRICKLE_S = 10.0


class Trickle:
    """Sends the response headers, then one byte of body every 0.1 s for `TRICKLE_S`: no single read times out."""

    def __init__(self) -> None:
        outer = self
        self.stop = threading.Event()

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a) -> None:
                pass

            def do_POST(self) -> None:
                self.rfile.read(int(self.headers["Content-Length"]))
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", "100000000")
                self.end_headers()
                end = time.monotonic() + TRICKLE_S  # (a bound, so that a client without a deadline fails, not hangs)
                try:
                    while not outer.stop.wait(0.1) and time.monotonic() < end:
                        self.wfile.write(b" ")
                        self.wfile.flush()
                except OSError:
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()


def test_the_timeout_bounds_the_whole_request() -> None:
    server = Trickle()
    try:
        t0 = time.perf_counter()
        with pytest.raises(LLMError) as info:
            openai_client(server.url, timeout_s=0.5, max_retries=0).complete(
                LLMRequest([Message("user", "write a program")]))
        elapsed = time.perf_counter() - t0
    finally:
        server.close()
    assert info.value.kind == "timeout" and elapsed < 6.0, elapsed  # 0.5 s and slack; before: the 10 s trickle


@pytest.mark.slow  # a Python process that imports the reasoner: seconds
def test_neusis_reason_is_interrupted_while_waiting_for_the_llm(silent: SilentServer) -> None:
    cmd = [sys.executable, "-m", "neusis", "reason", "a red SUV", "--llm", "openai", "--model", "coder",
           "--base-url", silent.url, "--timeout", "20", "--no-cache", "--no-trial"]
    rc, seconds, err = _stop_when_asked(cmd, lambda: silent.requests >= 1, signal.SIGINT)
    assert rc == 130 and seconds < STOP_WITHIN_S and "neusis: interrupted" in err, (rc, seconds, err)


# --------------------------------------------------------------------------- a cache that cannot be written

@contextlib.contextmanager
def unprivileged() -> Iterator[None]:
    """The block runs as a user for whom a folder this process made read-only is read-only: as root (which
    permissions do not stop) with the effective uid of `nobody`, else as it is."""
    if os.geteuid() != 0:
        yield
        return
    try:
        os.seteuid(NOBODY)
    except PermissionError:
        pytest.skip("running as root without CAP_SETUID: no way to make a folder read-only for this process")
    try:
        yield
    finally:
        os.seteuid(0)


@pytest.fixture()
def readonly_dir() -> Iterator[Path]:
    """A fresh folder (under the system temp folder, which every user may enter), later made read-only."""
    path = Path(tempfile.mkdtemp(prefix="neusis-ro-"))
    path.chmod(0o755)
    yield path
    for p in [path, *path.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    shutil.rmtree(path)


def _make_readonly(path: Path) -> None:
    for p in [*path.rglob("*"), path]:
        p.chmod(0o555 if p.is_dir() else 0o444)


def test_an_empty_read_only_cache_folder_is_not_used_and_said(readonly_dir: Path, tmp_path: Path,
                                                               sandbox: Sandbox) -> None:
    _make_readonly(readonly_dir)
    ProgramCache(tmp_path).close()  # (every import done before the switch: the interpreter is root's)
    with unprivileged():
        assert not os.access(readonly_dir, os.W_OK, effective_ids=os.access in os.supports_effective_ids)
        with pytest.warns(CacheWarning, match="cannot be created or opened .*going on without a program cache"):
            cache = ProgramCache(readonly_dir)
        assert not cache.available
    rec = reasoner(sandbox, cache=cache).program_for("a red SUV")  # the reasoner goes on without it
    assert rec.source == "synthesizer" and list(readonly_dir.iterdir()) == []


def test_an_existing_read_only_cache_is_not_taken_for_corrupt(readonly_dir: Path, sandbox: Sandbox) -> None:
    cache = ProgramCache(readonly_dir)
    key = reasoner(sandbox, cache=cache).program_for("a red SUV").key
    cache.close()
    before = sorted(p.name for p in readonly_dir.rglob("*"))
    _make_readonly(readonly_dir)
    with unprivileged():
        with warnings_recorded() as caught:
            cache = ProgramCache(readonly_dir)
        assert not cache.available and cache.get(key) is None
    messages = [str(w.message) for w in caught if issubclass(w.category, CacheWarning)]
    assert len(messages) == 1 and "is read-only" in messages[0] and "going on without" in messages[0], messages
    assert "corrupt" not in messages[0] and "moved" not in messages[0]
    assert sorted(p.name for p in readonly_dir.rglob("*")) == before  # nothing moved aside
    for p in [readonly_dir, *readonly_dir.rglob("*")]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    assert ProgramCache(readonly_dir).get(key) is not None  # and nothing lost


@contextlib.contextmanager
def warnings_recorded() -> Iterator[list]:
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def test_a_cache_folder_under_a_file_is_not_used_and_said(tmp_path: Path, sandbox: Sandbox) -> None:
    """Works whoever runs it (root included): the folder cannot be made because its parent is a file."""
    (tmp_path / "file").write_text("not a folder")
    with pytest.warns(CacheWarning, match="cannot be created or opened.*NotADirectoryError"):
        cache = ProgramCache(tmp_path / "file" / "cache")
    assert not cache.available
    assert reasoner(sandbox, cache=cache).program_for("a red SUV").source == "synthesizer"


@pytest.mark.slow  # a Python process that imports the reasoner: seconds
def test_neusis_reason_with_an_unusable_cache_warns_and_answers(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("not a folder")
    env = {**_env(), "NEUSIS_CACHE_DIR": str(tmp_path / "file" / "cache")}
    done = subprocess.run([sys.executable, "-m", "neusis", "reason", "a red SUV", "--no-trial", "--json"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["source"] == "synthesizer"
    assert "going on without a program cache" in done.stderr


# ------------------------------------------------------------------------------------ whole missions

def _short_mission(limit_s: float = 2.0):
    from tests.scenes import bare_scenario

    s = bare_scenario([{"id": "red1", "type": "suv", "color": "red", "x": 10.0, "y": 0.0, "yaw": 0.3}])
    return s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})


def _mission_config(**update):
    from neusis.run_config import PRESETS

    return PRESETS["oracle"].model_copy(update={"sandbox": SandboxConfig(isolation="none"), **update})


@pytest.mark.slow  # two short missions
def test_a_mission_records_health_and_the_next_one_regenerates_the_quarantined_program(tmp_path: Path) -> None:
    from neusis.runner import MissionRunner
    from reasoner import PROGRAM_CONTRACT, PromptSet
    from reasoner.clients import LLMSettings
    from reasoner.replay_client import messages_key, messages_to_json

    scenario = _short_mission()
    msgs = PromptSet.load().messages(parse_description(scenario.mission.eois[0].description),
                                     PROGRAM_CONTRACT.for_registry(REGISTRY))
    recording = tmp_path / "llm.jsonl"  # the LLM answers the first prompt with a program that fails at run time
    recording.write_text(json.dumps({"key": messages_key(msgs), "messages": messages_to_json(msgs),
                                     "text": fenced(FAILS_AT_RUN_TIME), "model": "recorded"}) + "\n")
    config = _mission_config(llm=LLMSettings(kind="replay", replay=str(recording)))
    cache_dir = tmp_path / "cache"

    def fly(name: str) -> dict:
        metrics = MissionRunner(scenario, config, tmp_path / name, cache_dir=str(cache_dir)).run()
        assert metrics["status"] == "time_limit", metrics.get("error")
        events = [json.loads(line) for line in (tmp_path / name / "events.jsonl").read_text().splitlines()]
        return next(e for e in events if e["event"] == "program")

    first = fly("one")
    assert first["source"] == "llm"
    [entry] = ProgramCache(cache_dir).entries()
    assert entry.health.quarantined and entry.health.frames == entry.health.lost > 0
    second = fly("two")  # not served from the cache: the LLM is asked again (with the failure; not recorded)
    assert second["source"] == "synthesizer-fallback"
    assert second["attempts"][0]["source"] == "cache" and second["attempts"][0]["error"].startswith("quarantined")
    assert "no recorded response" in second["attempts"][1]["error"]


@pytest.mark.slow  # a short mission
def test_a_mission_with_an_unusable_cache_flies_and_warns(tmp_path: Path) -> None:
    from neusis.runner import MissionRunner

    (tmp_path / "file").write_text("not a folder")
    with pytest.warns(CacheWarning, match="going on without a program cache"):
        metrics = MissionRunner(_short_mission(), _mission_config(), tmp_path / "run",
                                cache_dir=str(tmp_path / "file" / "cache")).run()
    assert metrics["status"] == "time_limit", metrics.get("error")  # before: "error"
