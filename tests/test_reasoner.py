"""The reasoner: prompts, validation, LLM feedback and fallback, the program cache and the CLI."""

from __future__ import annotations

import json
import shutil
import sqlite3
import sys
import threading
import warnings
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

import mission.descriptions
from mission.descriptions import parse_description
from reasoner import (PROGRAM_CONTRACT, EOIQuery, LLMError, Program, ProgramCache, PromptSet, Reasoner, Sandbox,
                      extract_code, synthesize, validate_program)
from reasoner.cache import CacheWarning, cache_dir
from reasoner.clients import LLMSettings, make_client
from reasoner.llm import LLMRequest, Message
from reasoner.scripted_client import ScriptedLLM
from reasoner.openai_client import OpenAIClient, OpenAIConfig
from reasoner.prompts import PROMPTS_DIR, PromptError
from reasoner.synthesizer import MODEL_ID
from tests.reasoner_helpers import REGISTRY, reasoner
from tools.registry import Registry
CONTRACT = PROGRAM_CONTRACT.for_registry(REGISTRY)
TOOLS = sorted(REGISTRY.tools)
GOOD = synthesize(parse_description("a red SUV"), TOOLS).code


def fenced(code: str) -> str:
    return f"Sure.\n```python\n{code}```\nThat is all."


# ------------------------------------------------------------------------------------------ prompts

def test_prompt_shows_the_registry_api_examples_and_description() -> None:
    prompts = PromptSet.load()
    msgs = prompts.messages(parse_description("a blue or green sedan"), CONTRACT)
    assert [m.role for m in msgs] == ["system", "user"]
    assert REGISTRY.api_description() in msgs[0].content
    assert 'Write the program for this description: "a blue or green sedan"' in msgs[1].content
    assert all(e.code.strip() in msgs[1].content for e in prompts.examples) and len(prompts.examples) >= 3


def test_prompt_templates_fail_loudly(tmp_path: Path) -> None:
    shutil.copytree(PROMPTS_DIR, tmp_path / "p", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    base = PromptSet.load(tmp_path / "p")
    user = tmp_path / "p" / "program_user.txt"
    user.write_text(user.read_text().replace("$formula", "$formulae"))
    with pytest.raises(PromptError, match=r"unknown \['formulae'\], missing \['formula'\]"):
        PromptSet.load(tmp_path / "p")
    user.write_text(user.read_text().replace("$formulae", "$formula") + "\ncosts $5\n")
    with pytest.raises(PromptError, match=r"\$\$"):
        PromptSet.load(tmp_path / "p")
    user.write_text(user.read_text().replace("costs $5", "costs $$5"))
    assert PromptSet.load(tmp_path / "p").version != base.version  # the version is the content hash
    (tmp_path / "p" / "program_system.txt").unlink()
    with pytest.raises(PromptError, match="does not exist"):
        PromptSet.load(tmp_path / "p")


def test_extract_code_takes_the_first_python_block() -> None:
    assert extract_code("x\n```python\ndef f():\n    pass\n```\n```python\nother\n```") == "def f():\n    pass\n"
    assert extract_code("```\ndef g(): pass\n```") == "def g(): pass\n"
    assert extract_code("def h(): pass") == "def h(): pass\n"


# ------------------------------------------------------------------------- few-shot and synthesizer

@pytest.mark.parametrize("example", PromptSet.load().examples, ids=lambda e: e.name)
def test_every_few_shot_example_runs_against_the_real_tools(example, sandbox: Sandbox, real_frame) -> None:
    assert not isinstance(validate_program(example.code, TOOLS), type(validate_program("", TOOLS)))
    query = EOIQuery.from_description("e", parse_description(example.description))
    key = f"example-{example.name}"
    assert sandbox.load({key: Program(example.code)}) == {key: None}
    result = sandbox.run_frame(real_frame, [(key, query)])[0]
    assert result.ok, result.error
    assert result.candidates, "the frame shows cars: the example must report some"


@pytest.mark.parametrize("text", ["a red SUV", "a car that is not white", "an SUV", "a red SUV or a blue sedan"])
def test_synthesized_programs_run_and_classify_what_the_formula_needs(text, sandbox: Sandbox, real_frame) -> None:
    d = parse_description(text)
    program = synthesize(d, TOOLS)
    assert ("classify_object_attributes" in program.code) == bool(d.colors)
    assert ("classify_object_types" in program.code) == bool(d.types)
    assert "red" not in program.code and "white" not in program.code  # parameterised, never hard-coded
    key = f"syn-{program.digest}"
    sandbox.load({key: program})
    result = sandbox.run_frame(real_frame, [(key, EOIQuery.from_description("e", d))])[0]
    assert result.ok and result.candidates
    assert all((c.colors is not None) == bool(d.colors) for c in result.candidates)


# ------------------------------------------------------------------------------- LLM and feedback

def test_valid_llm_program_is_accepted_and_cached(sandbox: Sandbox, tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    llm = ScriptedLLM([fenced(GOOD)], model_id="scripted")
    rec = reasoner(sandbox, llm, cache).program_for("a red SUV")
    assert rec.source == "llm" and rec.program.code == GOOD and len(rec.attempts) == 1
    again = reasoner(sandbox, ScriptedLLM([], model_id="scripted"), cache).program_for("a blue sedan")
    assert again.source == "cache" and again.program.code == GOOD  # same shape, other colours: one program
    other = reasoner(sandbox, ScriptedLLM([fenced(GOOD)], model_id="scripted"), cache).program_for("a blue or green sedan")
    assert other.source == "llm"  # another shape is another program
    entry = cache.get(rec.key)
    assert entry is not None and entry.model == "scripted" and entry.attempts == 1 and entry.status == "valid"


def test_errors_are_fed_back_until_the_llm_gets_it_right(sandbox: Sandbox) -> None:
    unknown_tool = GOOD.replace("find(frame", "detect_cars(frame")
    crashes = GOOD.replace("return candidates", "return candidates[0]")
    llm = ScriptedLLM(["I cannot write code.", fenced(unknown_tool), fenced(crashes), fenced(GOOD)])
    rec = reasoner(sandbox, llm, max_attempts=4).program_for("a red SUV")
    assert rec.source == "llm" and len(rec.attempts) == 4
    assert "unknown name 'detect_cars'" in rec.attempts[1].error
    assert rec.attempts[2].error.startswith(("runtime", "return_type"))
    fourth = llm.calls[3].messages
    assert fourth[-1].role == "user" and "Your program failed" in fourth[-1].content and "return" in fourth[-1].content
    assert [m.role for m in fourth] == ["system", "user", "assistant", "user", "assistant", "user", "assistant", "user"]


def test_no_valid_program_in_n_attempts_falls_back_to_the_synthesizer(sandbox: Sandbox, tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    llm = ScriptedLLM([fenced("import os\n")] * 3)
    rec = reasoner(sandbox, llm, cache, max_attempts=3).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback" and rec.model == MODEL_ID
    assert [a.source for a in rec.attempts] == ["llm", "llm", "llm", "synthesizer"]
    assert all("imports are not allowed" in a.error for a in rec.attempts[:3])
    assert cache.keys() == []  # a fallback is not cached in the LLM's name


def test_llm_errors_fall_back_at_once(sandbox: Sandbox) -> None:
    llm = ScriptedLLM([LLMError("connection", "connection refused")])
    rec = reasoner(sandbox, llm).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback" and len(llm.calls) == 1
    assert rec.attempts[0].error == "llm connection: connection refused"


def test_cache_key_changes_with_prompt_api_and_model(sandbox: Sandbox, tmp_path: Path) -> None:
    d = parse_description("a red SUV")
    r = reasoner(sandbox, ScriptedLLM([], model_id="m1"))
    k = r.key_for(d)
    assert r.key_for(parse_description("a blue sedan")) == k
    assert reasoner(sandbox, ScriptedLLM([], model_id="m2")).key_for(d) != k
    shutil.copytree(PROMPTS_DIR, tmp_path / "p", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    (tmp_path / "p" / "program_user.txt").write_text((tmp_path / "p" / "program_user.txt").read_text() + "\nBe brief.\n")
    changed = Reasoner(REGISTRY, ScriptedLLM([], model_id="m1"), prompts=PromptSet.load(tmp_path / "p"))
    assert changed.key_for(d) != k
    extended = Registry.discover(extra=["tests.reasoner_plugin_tools"])
    assert extended.api_hash() != REGISTRY.api_hash()
    assert Reasoner(extended, ScriptedLLM([], model_id="m1")).key_for(d) != k


# ------------------------------------------------- an OpenAI-compatible chat server on loopback

class _Server:
    def __init__(self) -> None:
        self.replies: list = []
        self.requests: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *a) -> None:  # quiet
                pass

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append(body)
                reply = outer.replies.pop(0) if outer.replies else (500, "no more replies")
                status, content = reply
                if status == "sleep":
                    import time
                    time.sleep(content)
                    status, content = 200, "late"
                if status == 200:
                    payload = {"id": "x", "object": "chat.completion", "created": 0, "model": body["model"],
                               "choices": [{"index": 0, "finish_reason": "stop",
                                            "message": {"role": "assistant", "content": content}}],
                               "usage": {"prompt_tokens": 10, "completion_tokens": 5, "total_tokens": 15}}
                    data, ctype = json.dumps(payload).encode(), "application/json"
                elif status == "garbage":
                    data, ctype, status = b"<html>oops</html>", "application/json", 200
                else:
                    data, ctype = json.dumps({"error": {"message": content}}).encode(), "application/json"
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", ctype)
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()


@pytest.fixture()
def server() -> Iterator[_Server]:
    s = _Server()
    yield s
    s.httpd.shutdown()


def client(url: str, **kw) -> OpenAIClient:
    return OpenAIClient(OpenAIConfig(model="coder", base_url=url, api_key="k", timeout_s=kw.pop("timeout_s", 5),
                                     max_retries=kw.pop("max_retries", 1), retry_backoff_s=0.01, **kw),
                        sleep=lambda s: None)


def test_loopback_openai_server_writes_the_program(server: _Server, sandbox: Sandbox) -> None:
    server.replies = [(200, fenced(GOOD))]
    rec = reasoner(sandbox, client(server.url)).program_for("a red SUV")
    assert rec.source == "llm" and rec.attempts[0].prompt_tokens == 10
    assert server.requests[0]["model"] == "coder" and "a red SUV" in server.requests[0]["messages"][1]["content"]


def test_loopback_openai_server_code_failing_validation_gets_feedback(server: _Server, sandbox: Sandbox) -> None:
    server.replies = [(200, fenced("def find_eoi(frame, query):\n    return open('/etc/passwd')\n")), (200, fenced(GOOD))]
    rec = reasoner(sandbox, client(server.url)).program_for("a red SUV")
    assert rec.source == "llm" and len(rec.attempts) == 2
    assert "Your program failed" in server.requests[1]["messages"][-1]["content"]


@pytest.mark.parametrize("replies, expect", [
    ([("garbage", None)] * 3, "bad_response"),
    ([(200, "   ")] * 3, "bad_response"),
    ([(401, "bad key")], "http"),
    ([(200, "no code here, sorry")] * 3, "syntax"),
])
def test_loopback_openai_server_misbehaving_falls_back(server: _Server, sandbox: Sandbox, replies, expect) -> None:
    server.replies = list(replies)
    rec = reasoner(sandbox, client(server.url)).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback"
    assert expect in rec.attempts[0].error


def test_loopback_openai_server_slow_times_out_and_falls_back(server: _Server, sandbox: Sandbox) -> None:
    server.replies = [("sleep", 1.0), ("sleep", 1.0)]
    rec = reasoner(sandbox, client(server.url, timeout_s=0.2, max_retries=1)).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback" and "llm timeout" in rec.attempts[0].error
    assert len(server.requests) == 2  # one retry on timeout, then give up


def test_server_down_falls_back(sandbox: Sandbox) -> None:
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    rec = reasoner(sandbox, client(f"http://127.0.0.1:{port}/v1", max_retries=0)).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback" and "llm connection" in rec.attempts[0].error


# ------------------------------------------------------------------------------------------ cache

def test_cache_location_option_env_default(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.delenv("NEUSIS_CACHE_DIR", raising=False)
    assert cache_dir(None).name == "cache"
    monkeypatch.setenv("NEUSIS_CACHE_DIR", str(tmp_path / "env"))
    assert cache_dir(None) == tmp_path / "env"
    assert cache_dir(tmp_path / "opt") == tmp_path / "opt"


def test_corrupt_cache_is_moved_aside_and_rebuilt(sandbox: Sandbox, tmp_path: Path) -> None:
    r = reasoner(sandbox, cache=ProgramCache(tmp_path))
    r.program_for("a red SUV")
    r.cache.close()
    (tmp_path / "programs" / "cache.db").write_bytes(b"this is not a database" * 100)
    with pytest.warns(CacheWarning, match="corrupt"):
        cache = ProgramCache(tmp_path)
    rec = reasoner(sandbox, cache=cache).program_for("a red SUV")
    assert rec.source == "synthesizer" and cache.keys() == [rec.key]
    assert list(tmp_path.glob("programs.corrupt-*"))


def test_locked_cache_is_bypassed_with_a_warning(sandbox: Sandbox, tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path, timeout_s=0.1)
    lock = sqlite3.connect(tmp_path / "programs" / "cache.db", timeout=0)
    lock.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.warns(CacheWarning, match="locked"):
            rec = reasoner(sandbox, cache=cache).program_for("a red SUV")
        assert rec.source == "synthesizer"
    finally:
        lock.rollback()
        lock.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert reasoner(sandbox, cache=cache).program_for("a red SUV").source == "synthesizer"  # stored now
        assert reasoner(sandbox, cache=cache).program_for("a blue sedan").source == "cache"


def test_edited_cached_program_that_breaks_is_regenerated(sandbox: Sandbox, tmp_path: Path) -> None:
    cache = ProgramCache(tmp_path)
    rec = reasoner(sandbox, cache=cache).program_for("a red SUV")
    entry = cache.get(rec.key)
    cache.put(type(entry)(**{**entry.__dict__, "code": "def find_eoi(frame, query):\n    return 1\n"}))
    again = reasoner(sandbox, cache=cache).program_for("a red SUV")
    assert again.source == "synthesizer" and again.program.code == rec.program.code


# -------------------------------------------------------------------------------------------- CLI

def test_cli_reason_then_cache_hit_then_export_edit_import(tmp_path: Path, capsys) -> None:
    from neusis.cli import main

    args = ["--cache-dir", str(tmp_path / "c")]
    assert main(["reason", "a red SUV", "--llm", "mock", *args]) == 0
    first = capsys.readouterr().out
    assert "written by llm (mock:" in first and "def find_eoi(frame, query):" in first
    assert "attempt 1 [llm mock:" in first and "unknown name 'hasattr'" in first and "attempt 2" in first
    assert main(["reason", "a blue sedan", "--llm", "mock", "--no-trial", *args]) == 0
    assert "from the cache" in capsys.readouterr().out
    assert main(["cache", *args, "list"]) == 0
    listing = capsys.readouterr().out
    assert "c0 & t0" in listing and "1 program(s)" in listing
    assert main(["cache", *args, "export", str(tmp_path / "x")]) == 0
    [path] = list((tmp_path / "x").glob("*.py"))
    text = path.read_text()
    path.write_text(text.replace("\n    return ", "\n    # edited by hand\n    return ", 1))
    bad = tmp_path / "x" / "bad.py"
    bad.write_text(text.splitlines()[0] + "\nimport os\n")
    assert main(["cache", *args, "import", str(tmp_path / "x")]) == 1
    out = capsys.readouterr().out
    assert f"{path.name}: accepted (edited)" in out and "bad.py: rejected: validation" in out
    assert main(["cache", *args, "show", path.stem[:8]]) == 0
    shown = capsys.readouterr().out
    assert "# edited by hand" in shown and "# status: edited" in shown
    assert main(["cache", *args, "clear"]) == 0 and "removed 1" in capsys.readouterr().out


def test_cli_reason_bad_description_is_one_line(capsys) -> None:
    from neusis.cli import main

    assert main(["reason", "a car", "--no-cache", "--no-trial"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("neusis: error:") and "names no colour" in err and err.count("\n") == 1




# -------------------------------------------------------------------------------------- mock LLM

def test_mock_llm_answers_from_the_requests_description_not_the_prompt(tmp_path: Path, sandbox: Sandbox) -> None:
    shutil.copytree(PROMPTS_DIR, tmp_path / "p", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    user = tmp_path / "p" / "program_user.txt"
    user.write_text(user.read_text().replace("Write the program for this description:", "The description is"))
    mock = make_client(LLMSettings(kind="mock"), TOOLS)
    rec = reasoner(sandbox, mock, prompts=PromptSet.load(tmp_path / "p")).program_for("a red SUV")
    assert rec.source == "llm" and rec.model == mock.model_id and rec.model.startswith("mock:")
    assert len(rec.attempts) == 2 and rec.attempts[0].error and rec.attempts[1].error is None  # retried after feedback
    assert rec.program.code != synthesize(rec.description, TOOLS).code  # a model's program, not the synthesizer's
    with pytest.raises(LLMError, match="no EOI description"):
        mock.complete(LLMRequest([Message("user", 'Write the program for this description: "a red car"')]))


def test_a_parsed_description_is_not_parsed_again(monkeypatch: pytest.MonkeyPatch, sandbox: Sandbox) -> None:
    d = parse_description("a red SUV")
    mock = make_client(LLMSettings(kind="mock"), TOOLS)

    def parse_again(text: str) -> None:
        raise AssertionError(f"{text!r} was parsed again")

    monkeypatch.setattr(mission.descriptions, "parse_description", parse_again)
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] == "reasoner" and hasattr(module, "parse_description"):
            monkeypatch.setattr(module, "parse_description", parse_again)
    rec = reasoner(sandbox, mock).program_for(d)
    assert rec.source == "llm" and rec.description is d
