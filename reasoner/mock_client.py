"""The `mock` LLM client (`--llm mock`): an offline stand-in that replays replies written like a chat model's.

The replies come from a transcript bundled with the package, `reasoner/transcripts/mock.jsonl`, not
from the synthesizer, so that the LLM path (prompt, reply, code extraction, validation, trial run,
error feedback, retry, cache) is fed what a model writes rather than the code it would have had
anyway. For each kind of description (`needs`: `colour+type`, `colour` or `type`, what it names) the
transcript holds the replies of successive turns of one conversation: prose around a ```python
block, names and structure other than the synthesizer's, and first replies that are wrong:

* `colour+type` (every description the scenario generator writes, "a red SUV"): turn 0 calls
  `hasattr`, which validation rejects; turn 1, after the feedback, is the corrected program.
* `colour` ("a car that is not white"): turn 0 is right at once, with a second code block after it.
* `type` ("an SUV"): turn 0 passes validation but fails the trial run (it gives the classifier the
  mask, not the Detection); turn 1 is the corrected program. Under `--no-trial` turn 0 is accepted,
  as a real model's would be (the built-in tools run it, against the tool API's types).
* each kind's last turn is yet another program, for a conversation that holds more rejected replies
  (a quarantined program's feedback); it locates cars without depth under the mask from the box centre.

The first accepted program of each kind reports the same candidates as the synthesizer's. A request
gets the reply of its description's kind for the number of assistant turns already in its messages
(the last reply when there are more), `$description` and `$formula` filled in; the prompt text is
not read. The model id carries the transcript's content hash, so an edited transcript misses the
program cache.
"""

from __future__ import annotations

import hashlib
import json
import string
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from mission.descriptions import Description

from .llm import Completion, LLMError, LLMRequest

#: The transcript header's `format` value.
FORMAT = "neusis-mock-transcript"
#: The kinds of description a transcript answers, by what the description names.
NEEDS = ("colour+type", "colour", "type")
_FIELDS = {"description": "a red SUV", "formula": "color_red & type_suv"}


def needs_of(description: Description) -> str:
    """The transcript kind of a description: `colour+type`, `colour` or `type`, by the attributes it names."""
    if description.colors and description.types:
        return "colour+type"
    return "colour" if description.colors else "type"


def bundled_transcript() -> tuple[str, str]:
    """The text of the transcript shipped in the package, and where it is."""
    item = resources.files("reasoner").joinpath("transcripts", "mock.jsonl")
    return item.read_text(encoding="utf-8"), str(item)


@dataclass(frozen=True)
class Transcript:
    """A mock transcript: the tools its programs call, and the replies of each kind by turn."""

    tools: tuple[str, ...]
    replies: dict[str, tuple[str, ...]]
    digest: str

    @classmethod
    def parse(cls, text: str, where: str) -> "Transcript":
        """A transcript from its JSON Lines text (a header, then one reply a line); ValueError naming the line."""
        lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
        if not lines:
            raise ValueError(f"mock transcript {where} is empty")
        header = _json(lines[0][1], f"{where}, line {lines[0][0]}")
        if header.get("format") != FORMAT or header.get("version") != 1:
            raise ValueError(f"mock transcript {where}, line {lines[0][0]}: the header must have "
                             f"format {FORMAT!r} and version 1")
        tools = header.get("tools")
        if not isinstance(tools, list) or not all(isinstance(t, str) for t in tools):
            raise ValueError(f"mock transcript {where}: the header's 'tools' must be a list of tool names")
        turns: dict[str, dict[int, str]] = {}
        for n, line in lines[1:]:
            at = f"{where}, line {n}"
            record = _json(line, at)
            needs, turn, reply = record.get("needs"), record.get("turn"), record.get("text")
            if needs not in NEEDS:
                raise ValueError(f"mock transcript {at}: 'needs' must be one of {', '.join(NEEDS)}, got {needs!r}")
            if not isinstance(turn, int) or isinstance(turn, bool) or turn < 0:
                raise ValueError(f"mock transcript {at}: 'turn' must be a whole number >= 0, got {turn!r}")
            if not isinstance(reply, str) or not reply.strip():
                raise ValueError(f"mock transcript {at}: 'text' must be a non-empty string")
            try:
                string.Template(reply).substitute(_FIELDS)
            except (KeyError, ValueError) as exc:
                raise ValueError(f"mock transcript {at}: a '$' that is not $description or $formula "
                                 f"(write '$$'): {exc}") from exc
            if turn in turns.setdefault(needs, {}):
                raise ValueError(f"mock transcript {at}: a second reply for {needs} turn {turn}")
            turns[needs][turn] = reply
        replies: dict[str, tuple[str, ...]] = {}
        for needs in NEEDS:
            got = turns.get(needs, {})
            if sorted(got) != list(range(len(got))) or not got:
                raise ValueError(f"mock transcript {where}: the {needs} replies must have turns 0, 1, ... "
                                 f"(got {sorted(got)})")
            replies[needs] = tuple(got[t] for t in range(len(got)))
        return cls(tuple(tools), replies, hashlib.sha256(text.encode("utf-8")).hexdigest()[:12])


def _json(line: str, where: str) -> dict[str, Any]:
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"mock transcript {where}: not JSON ({exc.msg})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"mock transcript {where}: expected a JSON object, got {type(data).__name__}")
    return data


class MockLLM:
    """Answers program requests from a mock transcript (the bundled one unless `transcript` names a file),
    by the request's description kind and how many assistant turns its conversation already holds."""

    def __init__(self, tools: Sequence[str], transcript: Path | None = None) -> None:
        self.tools = tuple(tools)
        if transcript is None:
            text, where = bundled_transcript()
        else:
            path = Path(transcript)
            if not path.is_file():
                raise LLMError("config", f"mock transcript {path} does not exist")
            text, where = path.read_text(encoding="utf-8"), str(path)
        try:
            self.transcript = Transcript.parse(text, where)
        except ValueError as exc:
            raise LLMError("config", str(exc)) from exc
        self._where = where

    @property
    def model_id(self) -> str:
        """`mock:` and the transcript's content hash (part of the program-cache key)."""
        return f"mock:{self.transcript.digest}"

    def complete(self, request: LLMRequest) -> Completion:
        """The transcript's reply for the request's description kind and turn, its prose filled in."""
        d = request.description
        if d is None:
            raise LLMError("bad_response", "mock LLM: the request carries no EOI description")
        missing = [t for t in self.transcript.tools if t not in self.tools]
        if missing:
            raise LLMError("config", f"mock LLM: the programs of {self._where} call {', '.join(missing)}, "
                                     "which this tool registry lacks")
        replies = self.transcript.replies[needs_of(d)]
        turn = sum(m.role == "assistant" for m in request.messages)
        reply = replies[min(turn, len(replies) - 1)]
        text = string.Template(reply).substitute(description=f'"{d.text}"', formula=d.formula_text)
        return Completion(text, self.model_id)
