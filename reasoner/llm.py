"""The one small interface every LLM client implements: chat messages in, text out (with usage and timing)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

Role = Literal["system", "user", "assistant"]
ErrorKind = Literal["timeout", "connection", "rate_limit", "http", "bad_response", "config"]


@dataclass(frozen=True)
class Message:
    """One chat message."""

    role: Role
    content: str

    def __post_init__(self) -> None:
        if self.role not in ("system", "user", "assistant"):
            raise ValueError(f"message role must be system, user or assistant, got {self.role!r}")
        if not isinstance(self.content, str):
            raise ValueError(f"message content must be text, got {type(self.content).__name__}")


@dataclass(frozen=True)
class Usage:
    """Token counts reported by the server (0 when it reports none)."""

    prompt_tokens: int = 0
    completion_tokens: int = 0


@dataclass(frozen=True)
class Completion:
    """What a client returns: the text, the model that wrote it, usage, wall time and tries taken."""

    text: str
    model: str
    usage: Usage = field(default_factory=Usage)
    seconds: float = 0.0
    attempts: int = 1


class LLMError(RuntimeError):
    """A client could not produce a completion; `kind` says why (timeout, connection, rate_limit, http,
    bad_response, config) and `retryable` whether trying again later may help."""

    def __init__(self, kind: ErrorKind, message: str, status: int | None = None, attempts: int = 1) -> None:
        super().__init__(message)
        self.kind: ErrorKind = kind
        self.status = status
        self.attempts = attempts

    @property
    def retryable(self) -> bool:
        return self.kind in ("timeout", "connection", "rate_limit")


@runtime_checkable
class LLMClient(Protocol):
    """Anything that turns chat messages into a completion. `model_id` is part of the program-cache key."""

    @property
    def model_id(self) -> str:
        ...

    def complete(self, messages: Sequence[Message]) -> Completion:
        """Return the model's reply to `messages`, or raise LLMError."""
        ...
