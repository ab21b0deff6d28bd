"""The one small interface every LLM client implements: a request (chat messages) in, text out (with usage and timing)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

from mission.descriptions import Description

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
class LLMRequest:
    """What a client is asked: the chat messages, and the parsed EOI description they ask a program for.
    `description` is the request's structured side: real clients send only the messages, offline stand-ins
    (the `mock` client) read it instead of parsing the prompt."""

    messages: tuple[Message, ...]
    description: Description | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "messages", tuple(self.messages))
        if not all(isinstance(m, Message) for m in self.messages):
            raise ValueError("a request's messages must be Message objects")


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
    """Anything that turns a request into a completion. `model_id` is part of the program-cache key."""

    @property
    def model_id(self) -> str:
        ...

    def complete(self, request: LLMRequest) -> Completion:
        """Return the model's reply to `request.messages`, or raise LLMError."""
        ...
