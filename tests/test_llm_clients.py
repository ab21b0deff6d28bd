"""LLM clients through their public interfaces: OpenAI-compatible HTTP (against a loopback server), the
scripted / recording / replaying mocks, and a tiny local transformers model."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest

from reasoner.llm import Completion, LLMClient, LLMError, LLMRequest, Message
from reasoner.local_client import LocalLM, LocalLMConfig, plain_prompt
from reasoner.openai_client import MAX_RETRY_AFTER_S, OpenAIClient, OpenAIConfig
from reasoner.replay_client import RecordingLLM, ReplayLLM, messages_key
from reasoner.scripted_client import ScriptedLLM

MESSAGES = [Message("system", "You write programs."), Message("user", "Find the red car.")]
REQUEST = LLMRequest(MESSAGES)
ENV_VARS = ("NEUSIS_LLM_BASE_URL", "NEUSIS_LLM_API_KEY", "OPENAI_API_KEY", "OPENAI_BASE_URL")


# --------------------------------------------------------------------------- a fake OpenAI server


@dataclass
class Reply:
    """How the fake server answers one request: a chat completion with `content` unless `body` is given."""

    status: int = 200
    content: str | None = "result = find('car')"
    body: bytes | dict[str, Any] | None = None
    delay_s: float = 0.0
    headers: dict[str, str] = field(default_factory=dict)
    content_type: str = "application/json"


def error_body(message: str, kind: str = "invalid_request_error") -> dict[str, Any]:
    return {"error": {"message": message, "type": kind, "param": None, "code": None}}


class FakeOpenAIServer:
    """A loopback HTTP server speaking POST /v1/chat/completions; plays `script` in order, then normal replies."""

    def __init__(self) -> None:
        self.script: list[Reply] = []
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # keep test output quiet
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", 0))
                raw = self.rfile.read(length)
                with server._lock:
                    server.requests.append(json.loads(raw))
                    server.headers.append({k.lower(): v for k, v in self.headers.items()})
                    reply = server.script.pop(0) if server.script else Reply()
                if self.path != "/v1/chat/completions":
                    reply = Reply(status=404, body=error_body(f"no route {self.path}"))
                time.sleep(reply.delay_s)
                if reply.body is None:
                    payload: bytes = json.dumps(server.completion(reply.content, server.requests[-1])).encode()
                elif isinstance(reply.body, dict):
                    payload = json.dumps(reply.body).encode()
                else:
                    payload = reply.body
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", reply.content_type)
                    self.send_header("Content-Length", str(len(payload)))
                    for name, value in reply.headers.items():
                        self.send_header(name, value)
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout tests)
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.base_url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)

    @staticmethod
    def completion(content: str | None, request: dict[str, Any]) -> dict[str, Any]:
        return {
            "id": "chatcmpl-test",
            "object": "chat.completion",
            "created": 1700000000,
            "model": f"served-{request.get('model')}",
            "choices": [
                {"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}
            ],
            "usage": {"prompt_tokens": 11, "completion_tokens": 7, "total_tokens": 18},
        }

    def __enter__(self) -> FakeOpenAIServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server() -> Iterator[FakeOpenAIServer]:
    with FakeOpenAIServer() as s:
        yield s


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ENV_VARS:
        monkeypatch.delenv(name, raising=False)


class SleepLog:
    """An injected sleep that records the delays instead of waiting."""

    def __init__(self) -> None:
        self.delays: list[float] = []

    def __call__(self, seconds: float) -> None:
        self.delays.append(seconds)


def make_client(base_url: str, sleep: SleepLog | None = None, **overrides: Any) -> OpenAIClient:
    settings: dict[str, Any] = {"model": "tiny-coder", "base_url": base_url, "timeout_s": 2.0, "max_retries": 2}
    settings.update(overrides)
    return OpenAIClient(OpenAIConfig(**settings), sleep=sleep or SleepLog())


def unused_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- OpenAIClient over HTTP


def test_normal_reply_and_request_body(server: FakeOpenAIServer) -> None:
    client = make_client(server.base_url, temperature=0.3, max_tokens=77, seed=5)
    assert isinstance(client, LLMClient)
    assert client.model_id == f"openai:tiny-coder@{server.base_url}"
    result = client.complete(REQUEST)
    assert isinstance(result, Completion)
    assert result.text == "result = find('car')"
    assert result.model == "served-tiny-coder"
    assert (result.usage.prompt_tokens, result.usage.completion_tokens) == (11, 7)
    assert result.attempts == 1 and result.seconds > 0
    (body,) = server.requests
    assert body["model"] == "tiny-coder"
    assert body["messages"] == [{"role": m.role, "content": m.content} for m in MESSAGES]
    assert body["temperature"] == 0.3 and body["max_tokens"] == 77 and body["seed"] == 5
    assert server.headers[0]["authorization"] == "Bearer not-needed"  # local server, no key set


def test_seed_is_omitted_when_unset(server: FakeOpenAIServer) -> None:
    make_client(server.base_url).complete(REQUEST)
    assert "seed" not in server.requests[0]
    assert server.requests[0]["temperature"] == 0.0 and server.requests[0]["max_tokens"] == 1024


def test_missing_usage_and_model_fall_back(server: FakeOpenAIServer) -> None:
    body = FakeOpenAIServer.completion("ok", {})
    del body["usage"], body["model"]
    server.script = [Reply(body=body)]
    result = make_client(server.base_url).complete(REQUEST)
    assert result.model == "tiny-coder"
    assert (result.usage.prompt_tokens, result.usage.completion_tokens) == (0, 0)


def test_slow_server_times_out_after_bounded_retries(server: FakeOpenAIServer) -> None:
    server.script = [Reply(delay_s=0.6)] * 3
    sleep = SleepLog()
    client = make_client(server.base_url, sleep, timeout_s=0.2, max_retries=2, retry_backoff_s=0.5)
    with pytest.raises(LLMError) as info:
        client.complete(REQUEST)
    assert info.value.kind == "timeout" and info.value.retryable
    assert info.value.attempts == 3
    assert len(server.requests) == 3
    assert sleep.delays == [0.5, 1.0]  # exponential backoff, injected
    assert "tiny-coder" in str(info.value) and server.base_url in str(info.value)


def test_rate_limit_then_success(server: FakeOpenAIServer) -> None:
    server.script = [Reply(status=429, body=error_body("slow down", "rate_limit_error"))]
    sleep = SleepLog()
    result = make_client(server.base_url, sleep, retry_backoff_s=0.25).complete(REQUEST)
    assert result.text == "result = find('car')"
    assert result.attempts == 2 and len(server.requests) == 2
    assert sleep.delays == [0.25]


def test_retry_after_header_is_honoured_and_capped(server: FakeOpenAIServer) -> None:
    server.script = [
        Reply(status=429, body=error_body("wait"), headers={"Retry-After": "3"}),
        Reply(status=429, body=error_body("wait"), headers={"Retry-After": "100000"}),
    ]
    sleep = SleepLog()
    result = make_client(server.base_url, sleep).complete(REQUEST)
    assert result.attempts == 3
    assert sleep.delays == [3.0, MAX_RETRY_AFTER_S]


def test_rate_limit_exhausted(server: FakeOpenAIServer) -> None:
    server.script = [Reply(status=429, body=error_body("quota"))] * 2
    with pytest.raises(LLMError) as info:
        make_client(server.base_url, max_retries=1).complete(REQUEST)
    assert info.value.kind == "rate_limit" and info.value.status == 429 and info.value.attempts == 2
    assert "quota" in str(info.value)


def test_server_error_then_success(server: FakeOpenAIServer) -> None:
    server.script = [Reply(status=500, body=error_body("boom", "server_error"))]
    sleep = SleepLog()
    result = make_client(server.base_url, sleep).complete(REQUEST)
    assert result.attempts == 2 and len(sleep.delays) == 1


def test_server_error_exhausted(server: FakeOpenAIServer) -> None:
    server.script = [Reply(status=503, body=error_body("overloaded"))] * 3
    with pytest.raises(LLMError) as info:
        make_client(server.base_url).complete(REQUEST)
    assert info.value.kind == "http" and info.value.status == 503 and info.value.attempts == 3
    assert "503" in str(info.value) and "overloaded" in str(info.value)


@pytest.mark.parametrize("status", [400, 401, 403, 404, 422])
def test_client_errors_fail_fast(server: FakeOpenAIServer, status: int) -> None:
    server.script = [Reply(status=status, body=error_body(f"the server says no ({status})"))]
    sleep = SleepLog()
    with pytest.raises(LLMError) as info:
        make_client(server.base_url, sleep).complete(REQUEST)
    err = info.value
    assert err.kind == "http" and err.status == status and err.attempts == 1 and not err.retryable
    assert len(server.requests) == 1 and sleep.delays == []
    message = str(err)
    assert str(status) in message and "the server says no" in message
    assert server.base_url in message and "tiny-coder" in message


def test_wrong_base_url_path_is_a_404(server: FakeOpenAIServer) -> None:
    with pytest.raises(LLMError) as info:
        make_client(server.base_url.removesuffix("/v1") + "/nope").complete(REQUEST)
    assert info.value.kind == "http" and info.value.status == 404 and "no route" in str(info.value)


@pytest.mark.parametrize(
    "reply",
    [
        Reply(body=b"<html>not json</html>", content_type="text/html"),
        Reply(body=b'{"id": "x", "choi'),  # broken JSON labelled application/json
        Reply(body={"id": "x", "object": "chat.completion", "created": 1, "model": "m"}),
        Reply(body={"id": "x", "object": "chat.completion", "created": 1, "model": "m", "choices": []}),
        Reply(content=""),
        Reply(content="   \n"),
        Reply(content=None),
    ],
    ids=["html", "broken-json", "no-choices", "empty-choices", "empty-content", "blank-content", "null-content"],
)
def test_bad_responses(server: FakeOpenAIServer, reply: Reply) -> None:
    server.script = [reply]
    with pytest.raises(LLMError) as info:
        make_client(server.base_url).complete(REQUEST)
    assert info.value.kind == "bad_response" and info.value.attempts == 1
    assert len(server.requests) == 1  # a malformed answer is not retried


def test_server_down_is_a_connection_error_after_retries() -> None:
    sleep = SleepLog()
    client = make_client(f"http://127.0.0.1:{unused_port()}/v1", sleep, max_retries=2)
    with pytest.raises(LLMError) as info:
        client.complete(REQUEST)
    assert info.value.kind == "connection" and info.value.attempts == 3 and len(sleep.delays) == 2
    assert "127.0.0.1" in str(info.value)


def test_no_retries_when_max_retries_is_zero() -> None:
    sleep = SleepLog()
    with pytest.raises(LLMError) as info:
        make_client(f"http://127.0.0.1:{unused_port()}/v1", sleep, max_retries=0).complete(REQUEST)
    assert info.value.attempts == 1 and sleep.delays == []


# --------------------------------------------------------------------------- configuration


def test_missing_key_and_base_url_is_a_config_error() -> None:
    with pytest.raises(LLMError) as info:
        OpenAIClient(OpenAIConfig(model="gpt-4o-mini"))
    assert info.value.kind == "config"
    for name in ("NEUSIS_LLM_API_KEY", "OPENAI_API_KEY", "NEUSIS_LLM_BASE_URL"):
        assert name in str(info.value)


def test_config_rejects_unknown_fields_and_bad_values() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        OpenAIConfig(model="m", temprature=0.1)  # type: ignore[call-arg]
    with pytest.raises(ValidationError):
        OpenAIConfig(model="m", max_retries=-1)
    with pytest.raises(ValidationError):
        OpenAIConfig()  # type: ignore[call-arg]
    assert "sk-secret" not in repr(OpenAIConfig(model="m", api_key="sk-secret"))


def test_env_base_url_and_keys(server: FakeOpenAIServer, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NEUSIS_LLM_BASE_URL", server.base_url)
    monkeypatch.setenv("OPENAI_API_KEY", "sk-openai")
    client = OpenAIClient(OpenAIConfig(model="m"), sleep=SleepLog())
    assert client.model_id == f"openai:m@{server.base_url}"
    client.complete(REQUEST)
    assert server.headers[-1]["authorization"] == "Bearer sk-openai"

    monkeypatch.setenv("NEUSIS_LLM_API_KEY", "sk-neusis")  # takes precedence over OPENAI_API_KEY
    OpenAIClient(OpenAIConfig(model="m"), sleep=SleepLog()).complete(REQUEST)
    assert server.headers[-1]["authorization"] == "Bearer sk-neusis"

    OpenAIClient(OpenAIConfig(model="m", api_key="sk-explicit"), sleep=SleepLog()).complete(REQUEST)
    assert server.headers[-1]["authorization"] == "Bearer sk-explicit"


def test_openai_default_url_with_key_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    monkeypatch.setenv("OPENAI_BASE_URL", "http://127.0.0.1:1/v1")  # must not silently redirect the client
    client = OpenAIClient(OpenAIConfig(model="gpt-4o-mini"))
    assert client.model_id == "openai:gpt-4o-mini@api.openai.com"
    assert client.config.resolved_api_key() == "sk-test"


# --------------------------------------------------------------------------- ScriptedLLM


def test_scripted_llm_plays_its_script() -> None:
    llm = ScriptedLLM(
        ["first", lambda request: f"echo {request.messages[-1].content}", LLMError("timeout", "scripted timeout"), "last"],
        model_id="mock:test",
    )
    assert isinstance(llm, LLMClient) and llm.model_id == "mock:test"
    assert llm.complete(REQUEST).text == "first"
    assert llm.complete(REQUEST).text == "echo Find the red car."
    with pytest.raises(LLMError, match="scripted timeout"):
        llm.complete(REQUEST)
    result = llm.complete(LLMRequest([Message("user", "again")]))
    assert result.text == "last" and result.model == "mock:test"
    assert len(llm.calls) == 4 and llm.calls[3].messages == (Message("user", "again"),)
    with pytest.raises(LLMError) as info:
        llm.complete(REQUEST)
    assert info.value.kind == "bad_response" and "no more responses (4 used)" in str(info.value)


def test_scripted_llm_exception_class_and_bad_callable() -> None:
    llm = ScriptedLLM([ValueError, lambda request: None])  # type: ignore[list-item,return-value]
    with pytest.raises(ValueError):
        llm.complete(REQUEST)
    with pytest.raises(LLMError, match="not text"):
        llm.complete(REQUEST)


# --------------------------------------------------------------------------- RecordingLLM + ReplayLLM


def test_record_then_replay_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "rec" / "llm.jsonl"
    other = [Message("user", "Count the trucks.")]
    inner = ScriptedLLM(["a1", "b1", "a2"], model_id="openai:tiny@local")
    recorder = RecordingLLM(inner, path)
    assert recorder.model_id == "openai:tiny@local"
    texts = [recorder.complete(REQUEST).text, recorder.complete(LLMRequest(other)).text, recorder.complete(REQUEST).text]
    assert texts == ["a1", "b1", "a2"]

    lines = path.read_text(encoding="utf-8").splitlines()
    assert len(lines) == 3
    first = json.loads(lines[0])
    assert first["key"] == messages_key(MESSAGES) and first["text"] == "a1"
    assert first["messages"][1] == {"role": "user", "content": "Find the red car."}
    assert first["model"] == "openai:tiny@local"

    replay = ReplayLLM(path)
    assert isinstance(replay, LLMClient)
    assert replay.model_id == "replay:openai:tiny@local"
    assert len(replay) == 3
    # a prompt recorded twice replays in order, then repeats its last answer
    assert [replay.complete(REQUEST).text for _ in range(3)] == ["a1", "a2", "a2"]
    assert replay.complete(LLMRequest(other)).text == "b1"
    assert ReplayLLM(path, model_id="fixture").model_id == "fixture"

    with pytest.raises(LLMError) as info:
        replay.complete(LLMRequest([Message("user", "never recorded")]))
    assert info.value.kind == "bad_response"
    assert "no recorded response for this prompt" in str(info.value) and str(path) in str(info.value)


def test_key_depends_on_roles_and_content() -> None:
    assert messages_key([Message("user", "x")]) != messages_key([Message("system", "x")])
    assert messages_key([Message("user", "x")]) != messages_key([Message("user", "x ")])
    assert messages_key([Message("user", "ü")]) == messages_key([Message("user", "ü")])


def test_recording_does_not_record_failures(tmp_path: Path) -> None:
    path = tmp_path / "llm.jsonl"
    recorder = RecordingLLM(ScriptedLLM([LLMError("http", "nope", status=400), "ok"]), path)
    with pytest.raises(LLMError):
        recorder.complete(REQUEST)
    assert not path.exists()
    recorder.complete(REQUEST)
    assert len(path.read_text().splitlines()) == 1


def test_recording_after_a_torn_line_keeps_records_separate(tmp_path: Path) -> None:
    path = tmp_path / "llm.jsonl"
    RecordingLLM(ScriptedLLM(["one"]), path).complete(REQUEST)
    with open(path, "a", encoding="utf-8") as f:
        f.write('{"key": "trunc')  # an interrupted write
    RecordingLLM(ScriptedLLM(["two"]), path).complete(LLMRequest([Message("user", "next")]))
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[2])["text"] == "two"
    with pytest.raises(ValueError, match="line 2"):
        ReplayLLM(path)


@pytest.mark.parametrize(
    "bad_line",
    [
        "{not json",
        "[1, 2]",
        '{"key": "k"}',
        '{"key": "k", "text": "t", "messages": [{"role": "user", "content": "x"}]}',
    ],
    ids=["not-json", "not-object", "no-text", "key-mismatch"],
)
def test_corrupt_replay_line_is_named(tmp_path: Path, bad_line: str) -> None:
    path = tmp_path / "llm.jsonl"
    RecordingLLM(ScriptedLLM(["one", "two"]), path).complete(REQUEST)
    with open(path, "a", encoding="utf-8") as f:
        f.write("\n" + bad_line + "\n")  # a blank line 2 is skipped; line 3 is bad
    with pytest.raises(ValueError) as info:
        ReplayLLM(path)
    assert str(path) in str(info.value) and "line 3" in str(info.value)


def test_replay_missing_file(tmp_path: Path) -> None:
    with pytest.raises(LLMError) as info:
        ReplayLLM(tmp_path / "absent.jsonl")
    assert info.value.kind == "config" and "absent.jsonl" in str(info.value)


# --------------------------------------------------------------------------- LocalLM


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A random-init one-layer GPT-2 with a byte-level BPE tokenizer trained offline, saved to a tmp dir."""
    import torch
    import transformers
    from tokenizers import ByteLevelBPETokenizer

    bpe = ByteLevelBPETokenizer()
    bpe.train_from_iterator(
        ["the drone searches the field", "find the red car near the river", "a blue truck is parked by the road"],
        vocab_size=300,
        min_frequency=1,
        special_tokens=["<|endoftext|>", "<pad>"],
    )
    tokenizer = transformers.PreTrainedTokenizerFast(
        tokenizer_object=bpe._tokenizer, eos_token="<|endoftext|>", pad_token="<pad>"
    )
    config = transformers.GPT2Config(
        n_layer=1, n_head=2, n_embd=32, n_positions=256, vocab_size=len(tokenizer),
        bos_token_id=tokenizer.eos_token_id, eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id,
    )
    torch.manual_seed(0)
    model = transformers.GPT2LMHeadModel(config)
    path = tmp_path_factory.mktemp("tiny-gpt2")
    model.save_pretrained(path)
    tokenizer.save_pretrained(path)
    return path


def test_local_lm_generates_new_text(tiny_checkpoint: Path) -> None:
    llm = LocalLM(LocalLMConfig(path=str(tiny_checkpoint), max_new_tokens=8))
    assert isinstance(llm, LLMClient)
    assert llm.model_id == f"local:{tiny_checkpoint}"
    result = llm.complete(REQUEST)
    assert isinstance(result.text, str) and result.text
    assert "Find the red car" not in result.text  # only the new tokens come back
    assert result.model == llm.model_id and result.attempts == 1 and result.seconds > 0
    assert result.usage.prompt_tokens > 0 and 0 < result.usage.completion_tokens <= 8
    assert llm.complete(REQUEST).text == result.text  # greedy decoding is deterministic


TEMPLATE = (
    "{% for m in messages %}<{{ m['role'] }}>{{ m['content'] }}\n{% endfor %}"
    "{% if add_generation_prompt %}<assistant>{% endif %}"
)


def _greedy(path: Path, prompt: str, max_new_tokens: int) -> str:
    """What the checkpoint at `path` generates greedily after `prompt` (tokenized without special tokens)."""
    import torch
    import transformers

    tokenizer = transformers.AutoTokenizer.from_pretrained(str(path), local_files_only=True)
    model = transformers.AutoModelForCausalLM.from_pretrained(str(path), local_files_only=True).eval()
    ids = tokenizer(prompt, return_tensors="pt", add_special_tokens=False)
    with torch.no_grad():
        out = model.generate(**ids, max_new_tokens=max_new_tokens, do_sample=False,
                             pad_token_id=tokenizer.pad_token_id)
    return tokenizer.decode(out[0, ids["input_ids"].shape[1]:], skip_special_tokens=True)


def test_local_lm_uses_a_chat_template(tiny_checkpoint: Path, tmp_path: Path) -> None:
    import shutil

    import transformers

    path = tmp_path / "templated"
    shutil.copytree(tiny_checkpoint, path)
    tokenizer = transformers.AutoTokenizer.from_pretrained(str(path), local_files_only=True)
    tokenizer.chat_template = TEMPLATE
    tokenizer.save_pretrained(path)
    chat = [{"role": m.role, "content": m.content} for m in MESSAGES]
    templated = tokenizer.apply_chat_template(chat, add_generation_prompt=True, tokenize=False)
    assert templated == "<system>You write programs.\n<user>Find the red car.\n<assistant>"
    expected, without = _greedy(path, templated, 6), _greedy(path, plain_prompt(MESSAGES), 6)
    assert expected.strip() and expected != without  # so the reply tells which prompt the model was given
    templated_tokens = len(tokenizer(templated, add_special_tokens=False)["input_ids"])
    assert templated_tokens != len(tokenizer(plain_prompt(MESSAGES))["input_ids"])  # and so does the count

    result = LocalLM(LocalLMConfig(path=str(path), max_new_tokens=6)).complete(REQUEST)
    assert result.text == expected  # the reply of the model to the template's rendering of the messages
    assert result.usage.prompt_tokens == templated_tokens and 0 < result.usage.completion_tokens <= 6


def test_local_lm_sampling(tiny_checkpoint: Path) -> None:
    import torch

    sampler = LocalLM(LocalLMConfig(path=str(tiny_checkpoint), max_new_tokens=6, temperature=0.8))

    def sample(seed: int) -> str:
        """The sampled reply under `seed` ("" when the model sampled the end of text at once)."""
        torch.manual_seed(seed)
        try:
            return sampler.complete(REQUEST).text
        except LLMError as exc:
            assert exc.kind == "bad_response" and "generated no text" in str(exc)
            return ""

    greedy = LocalLM(LocalLMConfig(path=str(tiny_checkpoint), max_new_tokens=6)).complete(REQUEST).text
    sampled = [sample(seed) for seed in range(6)]
    assert len(set(sampled)) > 1, f"temperature > 0 samples: other seeds give other replies, got {sampled}"
    assert any(text and text != greedy for text in sampled), f"no sample differs from the greedy {greedy!r}"
    assert [sample(seed) for seed in range(6)] == sampled  # the same seeds give the same samples


def test_local_lm_missing_path_is_a_config_error(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-model"
    with pytest.raises(LLMError) as info:
        LocalLM(LocalLMConfig(path=str(missing)))
    assert info.value.kind == "config" and str(missing) in str(info.value)
    assert "local transformers checkpoint directory" in str(info.value)

    (tmp_path / "empty").mkdir()
    with pytest.raises(LLMError, match="config.json"):
        LocalLM(LocalLMConfig(path=str(tmp_path / "empty")))
