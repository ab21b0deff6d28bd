"""Recording and replaying LLM calls: a recorder that wraps a real client, and a replayer that turns its file into a client."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .llm import Completion, LLMClient, LLMError, LLMRequest, Message


def messages_to_json(messages: Sequence[Message]) -> list[dict[str, str]]:
    """Messages as plain JSON-able dicts."""
    return [{"role": m.role, "content": m.content} for m in messages]


def messages_key(messages: Sequence[Message]) -> str:
    """The sha256 of the canonical JSON of `messages` (sorted keys, no spaces, UTF-8)."""
    canonical = json.dumps(messages_to_json(messages), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


class RecordingLLM:
    """Passes calls through to `inner` and appends each prompt and reply to a JSON-lines file."""

    def __init__(self, inner: LLMClient, path: Path) -> None:
        self.inner = inner
        self.path = Path(path)

    @property
    def model_id(self) -> str:
        return self.inner.model_id

    def complete(self, request: LLMRequest) -> Completion:
        """Ask `inner`, then durably append {key, messages, text, model, completion_model} as one line."""
        completion = self.inner.complete(request)
        record = {
            "key": messages_key(request.messages),
            "messages": messages_to_json(request.messages),
            "text": completion.text,
            "model": self.inner.model_id,
            "completion_model": completion.model,
        }
        self._append(json.dumps(record, ensure_ascii=False) + "\n")
        return completion

    def _append(self, line: str) -> None:
        """Append one whole line and fsync; a torn last line from an earlier crash is closed off first."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "ab") as f:
            data = line.encode("utf-8")
            if f.tell() > 0 and not _ends_with_newline(self.path):
                data = b"\n" + data
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1) == b"\n"


@dataclass(frozen=True)
class _Recorded:
    text: str
    model_id: str  # the recorded client's model_id
    completion_model: str  # the model the server reported


class ReplayLLM:
    """Answers prompts from a RecordingLLM file; a prompt recorded several times replays in order, then repeats."""

    def __init__(self, path: Path, model_id: str | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise LLMError("config", f"replay file {self.path} does not exist")
        self._records: dict[str, list[_Recorded]] = {}
        self._served: dict[str, int] = {}
        models: list[str] = []
        for lineno, line in enumerate(self.path.read_text(encoding="utf-8").splitlines(), start=1):
            if not line.strip():
                continue
            key, recorded = _parse_line(self.path, lineno, line)
            self._records.setdefault(key, []).append(recorded)
            if recorded.model_id not in models:
                models.append(recorded.model_id)
        if model_id is None:
            model_id = "replay:" + ("+".join(models) if models else self.path.name)
        self._model_id = model_id

    @property
    def model_id(self) -> str:
        return self._model_id

    def __len__(self) -> int:
        return sum(len(v) for v in self._records.values())

    def complete(self, request: LLMRequest) -> Completion:
        """The recorded reply to exactly these messages, or LLMError("bad_response") if none was recorded."""
        key = messages_key(request.messages)
        recorded = self._records.get(key)
        if not recorded:
            raise LLMError(
                "bad_response", f"no recorded response for this prompt in {self.path} (key {key[:16]}...)"
            )
        served = self._served.get(key, 0)
        self._served[key] = served + 1
        item = recorded[min(served, len(recorded) - 1)]
        return Completion(text=item.text, model=item.completion_model)


def _parse_line(path: Path, lineno: int, line: str) -> tuple[str, _Recorded]:
    """One record of a replay file, or a ValueError naming the file and line."""
    where = f"{path}, line {lineno}"
    try:
        data: Any = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"corrupt replay file {where}: not JSON ({exc.msg})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"corrupt replay file {where}: expected a JSON object, got {type(data).__name__}")
    for name in ("key", "text"):
        if not isinstance(data.get(name), str):
            raise ValueError(f"corrupt replay file {where}: field {name!r} missing or not a string")
    if "messages" in data:
        try:
            messages = [Message(role=m["role"], content=m["content"]) for m in data["messages"]]
        except (TypeError, KeyError, ValueError) as exc:
            raise ValueError(f"corrupt replay file {where}: bad 'messages' ({exc})") from exc
        if messages_key(messages) != data["key"]:
            raise ValueError(f"corrupt replay file {where}: 'key' does not match the hash of 'messages'")
    model_id = str(data.get("model") or "unknown")
    completion_model = str(data.get("completion_model") or model_id)
    return data["key"], _Recorded(text=data["text"], model_id=model_id, completion_model=completion_model)
