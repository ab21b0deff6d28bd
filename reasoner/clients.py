"""Choosing an LLM client by configuration: offline (none), mock, openai, local, replay."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from .llm import LLMClient, LLMError

LLMKind = Literal["offline", "mock", "openai", "local", "replay"]


class LLMSettings(BaseModel):
    """Which LLM writes programs. `offline`: none, the synthesizer does; `mock`: an offline stand-in that
    replays a bundled transcript of model-like replies (`reasoner.mock_client`), for offline runs of the LLM path."""

    model_config = ConfigDict(extra="forbid")

    kind: LLMKind = "offline"
    model: str | None = Field(None, description="model name (openai)")
    base_url: str | None = Field(None, description="OpenAI-compatible server URL (openai); else $NEUSIS_LLM_BASE_URL")
    api_key: str | None = Field(None, description="else $NEUSIS_LLM_API_KEY or $OPENAI_API_KEY")
    timeout_s: float = Field(60.0, gt=0)
    path: str | None = Field(None, description="local transformers checkpoint directory (local)")
    replay: str | None = Field(None, description="JSON Lines file of recorded responses (replay)")
    record: str | None = Field(None, description="append every response to this JSON Lines file")


def make_client(settings: LLMSettings, tools: Sequence[str]) -> LLMClient | None:
    """The client the settings describe (None for offline), wrapped in a recorder when `record` is set."""
    client: LLMClient | None
    if settings.kind == "offline":
        client = None
    elif settings.kind == "mock":
        from .mock_client import MockLLM

        client = MockLLM(tools)
    elif settings.kind == "openai":
        from .openai_client import OpenAIClient, OpenAIConfig

        if not settings.model:
            raise LLMError("config", "the openai client needs a model name (--model)")
        client = OpenAIClient(OpenAIConfig(model=settings.model, base_url=settings.base_url, api_key=settings.api_key,
                                           timeout_s=settings.timeout_s))
    elif settings.kind == "local":
        from .local_client import LocalLM, LocalLMConfig

        if not settings.path:
            raise LLMError("config", "the local client needs a checkpoint directory (--model-path)")
        client = LocalLM(LocalLMConfig(path=settings.path))
    else:
        from .replay_client import ReplayLLM

        if not settings.replay:
            raise LLMError("config", "the replay client needs a recording (--replay FILE)")
        client = ReplayLLM(Path(settings.replay))
    if settings.record and client is not None:
        from .replay_client import RecordingLLM

        client = RecordingLLM(client, Path(settings.record))
    return client
