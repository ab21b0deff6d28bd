"""The `mock` LLM: a bundled transcript of model-like replies that goes through the whole LLM path
(extraction, validation, trial run, feedback, retry, cache), and whose programs find what the synthesizer's find."""

from __future__ import annotations

import ast
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mission.descriptions import Description, parse_description
from mission.vocabulary import CAR_COLORS, describe
from reasoner import EOIQuery, LLMError, Program, ProgramCache, Sandbox, extract_code, synthesize, validate_program
from reasoner.clients import LLMSettings, make_client
from reasoner.llm import LLMRequest, Message
from reasoner.mock_client import FORMAT, MockLLM, Transcript, bundled_transcript, needs_of
from reasoner.program import Candidate
from reasoner.scripted_client import ScriptedLLM
from tests.reasoner_helpers import REGISTRY, reasoner

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
TOOLS = sorted(REGISTRY.tools)
#: A description of each kind the transcript answers.
KINDS = {"colour+type": "a red SUV", "colour": "a car that is not white", "type": "an SUV"}
#: Every description the scenario generator writes: each colour with "SUV", "sport utility vehicle" and "sedan".
GENERATED = [describe(c, t, w) for c in CAR_COLORS for t, w in (("suv", None), ("suv", "sport utility vehicle"),
                                                                  ("sedan", None))]


def mock() -> MockLLM:
    client = make_client(LLMSettings(kind="mock"), TOOLS)
    assert isinstance(client, MockLLM)
    return client


def spied(client: MockLLM, n: int = 5) -> ScriptedLLM:
    """`client` behind a ScriptedLLM that records each request (`.calls`)."""
    return ScriptedLLM([lambda r: client.complete(r).text] * n, model_id=client.model_id)


def local_names(code: str) -> set[str]:
    """The names a program binds: functions, arguments, variables."""
    names = set()
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            names.add(node.id)
        elif isinstance(node, ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.arg):
            names.add(node.arg)
    return names


# ------------------------------------------------------------------------------------ the transcript

def test_the_transcript_is_package_data() -> None:
    text, where = bundled_transcript()
    assert where.endswith("mock.jsonl") and json.loads(text.splitlines()[0])["format"] == FORMAT
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "transcripts/*.jsonl" in data["reasoner"]
    assert (ROOT / "reasoner" / "transcripts" / "mock.jsonl").is_file()
    assert mock().model_id == f"mock:{Transcript.parse(text, where).digest}"  # an edited transcript misses the cache


@pytest.mark.parametrize("needs, text", KINDS.items())
def test_the_mock_writes_like_a_model_not_like_the_synthesizer(needs: str, text: str) -> None:
    d = parse_description(text)
    assert needs_of(d) == needs
    synthesized = synthesize(d, TOOLS).code
    replies = mock().transcript.replies[needs]
    assert len(replies) >= 2
    for reply in replies:
        code = extract_code(reply)
        assert code != synthesized and reply.strip() != code.strip()
        before, _, _ = reply.partition("```")
        assert before.strip(), "prose before the code block"
        assert local_names(code) != local_names(synthesized)
        assert "for detection in detections:" not in code and "candidates = []" not in code


def test_the_transcript_has_a_reply_with_two_code_blocks_and_the_first_is_the_program() -> None:
    two = [r for rs in mock().transcript.replies.values() for r in rs if r.count("```python") == 2]
    assert two
    for reply in two:
        first, second = (block.split("```")[0] for block in reply.split("```python\n")[1:])
        assert extract_code(reply) == first and second.strip() not in first
        assert not isinstance(validate_program(first, TOOLS), type(validate_program("", TOOLS)))


def test_the_reply_follows_the_turns_of_the_conversation() -> None:
    client, d = mock(), parse_description("a silver sedan")
    first = [Message("system", "s"), Message("user", "u")]
    replies = client.transcript.replies["colour+type"]
    rounds: list[Message] = []
    for turn in range(len(replies) + 2):
        text = client.complete(LLMRequest([*first, *rounds], d)).text
        assert extract_code(text) == extract_code(replies[min(turn, len(replies) - 1)])
        rounds += [Message("assistant", text), Message("user", "Your program failed: ...")]
    reply = client.complete(LLMRequest(first, d)).text
    assert '"a silver sedan"' in reply and "color_silver & type_sedan" in reply and "$" not in reply


# --------------------------------------------------------------------------------- the LLM path

def test_a_description_is_retried_after_validation_feedback(sandbox: Sandbox, tmp_path: Path) -> None:
    client = mock()
    llm = spied(client)
    cache = ProgramCache(tmp_path)
    rec = reasoner(sandbox, llm, cache).program_for("a red SUV")
    assert rec.source == "llm" and rec.model == client.model_id
    assert [a.source for a in rec.attempts] == ["llm", "llm"]
    assert rec.attempts[0].error.startswith("validation") and "unknown name 'hasattr'" in rec.attempts[0].error
    assert rec.attempts[1].error is None
    assert rec.program.code == extract_code(client.transcript.replies["colour+type"][1])
    second = llm.calls[1].messages
    assert [m.role for m in second] == ["system", "user", "assistant", "user"]
    assert "hasattr" in second[2].content and second[3].content.startswith("Your program failed: validation")
    again = reasoner(sandbox, ScriptedLLM([], model_id=client.model_id), cache).program_for("a blue sedan")
    assert again.source == "cache" and again.program.code == rec.program.code  # cached under the mock's name


def test_a_description_is_retried_after_a_failed_trial_run(sandbox: Sandbox) -> None:
    client = mock()
    llm = spied(client)
    rec = reasoner(sandbox, llm).program_for("an SUV")
    assert rec.source == "llm" and len(rec.attempts) == 2 and rec.attempts[1].error is None
    first_code = rec.attempts[0].code
    assert first_code is not None and not isinstance(validate_program(first_code, TOOLS),
                                                     type(validate_program("", TOOLS)))  # it passed validation
    assert "'detection' must be Detection, got Mask" in rec.attempts[0].error  # the trial run caught it
    assert "got Mask" in llm.calls[1].messages[-1].content


@pytest.mark.parametrize("text", GENERATED)
def test_every_generated_description_gets_a_program_from_the_mock(text: str, sandbox: Sandbox) -> None:
    rec = reasoner(sandbox, mock()).program_for(text)
    assert rec.source == "llm" and [a.error is None for a in rec.attempts] == [False, True]


def test_the_mock_without_its_tools_is_a_config_error_and_the_synthesizer_takes_over(sandbox: Sandbox) -> None:
    client = MockLLM([t for t in TOOLS if t != "track"])
    with pytest.raises(LLMError, match="track") as info:
        client.complete(LLMRequest([Message("user", "u")], parse_description("a red SUV")))
    assert info.value.kind == "config"
    rec = reasoner(sandbox, client).program_for("a red SUV")
    assert rec.source == "synthesizer-fallback" and "llm config" in rec.attempts[0].error


# ----------------------------------------------------------------------------------- on a frame

def _same(a: Candidate, b: Candidate) -> bool:
    return (a.detection == b.detection and np.allclose(a.point.xyz, b.point.xyz) and a.track_id == b.track_id
            and (a.colors is None) == (b.colors is None) and dict(a.colors or {}) == dict(b.colors or {})
            and (a.types is None) == (b.types is None) and dict(a.types or {}) == dict(b.types or {}))


@pytest.mark.parametrize("text", KINDS.values())
def test_the_mocks_programs_find_what_the_synthesizers_find(text: str, sandbox: Sandbox, real_frame) -> None:
    d: Description = parse_description(text)
    rec = reasoner(sandbox, mock()).program_for(d)
    assert rec.source == "llm"
    programs = {f"mock-{rec.program.digest}": Program(rec.program.code),
                f"syn-{synthesize(d, TOOLS).digest}": synthesize(d, TOOLS)}
    assert set(sandbox.load(programs).values()) == {None}
    query = EOIQuery.from_description("e", d)
    ours, theirs = sandbox.run_frame(real_frame, [(k, query) for k in programs])
    assert ours.ok and theirs.ok, (ours.error, theirs.error)
    assert theirs.candidates, "the frame shows cars"
    assert len(ours.candidates) == len(theirs.candidates)
    assert all(_same(a, b) for a, b in zip(ours.candidates, theirs.candidates))


# ---------------------------------------------------------------------------------- bad transcripts

HEADER = json.dumps({"format": FORMAT, "version": 1, "tools": ["find"]})


EMPTY_REPLY = "Here:\n```python\ndef find_eoi(frame, query):\n    return []\n```"


def _line(needs: str, turn: int, text: str = EMPTY_REPLY) -> str:
    return json.dumps({"needs": needs, "turn": turn, "text": text})


GOOD_LINES = [_line(n, 0) for n in ("colour+type", "colour", "type")]


@pytest.mark.parametrize("lines, message", [
    ([], "is empty"),
    ([json.dumps({"format": "other", "version": 1, "tools": []}), *GOOD_LINES], "line 1: the header must have"),
    ([HEADER, *GOOD_LINES, "{not json"], "line 5: not JSON"),
    ([HEADER, *GOOD_LINES, _line("colour", 0)], "line 5: a second reply for colour turn 0"),
    ([HEADER, *GOOD_LINES, _line("type", 2)], r"the type replies must have turns 0, 1, ... \(got \[0, 2\]\)"),
    ([HEADER, *GOOD_LINES[:2]], "the type replies must have turns"),
    ([HEADER, *GOOD_LINES, _line("colour", 1, "costs $5")], "line 5: a '\\$' that is not"),
    ([HEADER, *GOOD_LINES, _line("size", 1)], "line 5: 'needs' must be one of"),
])
def test_a_bad_transcript_is_a_config_error_naming_the_line(tmp_path: Path, lines: list[str], message: str) -> None:
    path = tmp_path / "t.jsonl"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LLMError, match=message) as info:
        MockLLM(TOOLS, path)
    assert info.value.kind == "config" and str(path) in str(info.value)
    with pytest.raises(LLMError, match="does not exist"):
        MockLLM(TOOLS, tmp_path / "absent.jsonl")


def test_a_transcript_file_replaces_the_bundled_one(tmp_path: Path, sandbox: Sandbox) -> None:
    path = tmp_path / "t.jsonl"
    path.write_text("\n".join([HEADER, *GOOD_LINES]) + "\n")
    client = MockLLM(TOOLS, path)
    assert client.model_id != mock().model_id
    rec = reasoner(sandbox, client).program_for("a red SUV")
    assert rec.source == "llm" and rec.program.code == "def find_eoi(frame, query):\n    return []\n"
