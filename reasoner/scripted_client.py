"""A scripted LLM client for tests: replies, errors or callables played in order."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Union

from .llm import Completion, LLMError, LLMRequest

ScriptItem = Union[str, BaseException, type[BaseException], Callable[[LLMRequest], str]]


class ScriptedLLM:
    """Answers with scripted replies in order: a str is returned, an exception raised, a callable called with the request."""

    def __init__(self, responses: Sequence[ScriptItem], model_id: str = "mock") -> None:
        self._responses = list(responses)
        self._model_id = model_id
        self.calls: list[LLMRequest] = []

    @property
    def model_id(self) -> str:
        return self._model_id

    @property
    def remaining(self) -> int:
        """How many scripted replies are left."""
        return len(self._responses) - len(self.calls)

    def complete(self, request: LLMRequest) -> Completion:
        """Record the call and play the next scripted item."""
        used = len(self.calls)
        self.calls.append(request)
        if used >= len(self._responses):
            raise LLMError("bad_response", f"scripted LLM has no more responses ({used} used)")
        start = time.perf_counter()
        item = self._responses[used]
        if isinstance(item, BaseException) or (isinstance(item, type) and issubclass(item, BaseException)):
            raise item
        text = item if isinstance(item, str) else item(request)
        if not isinstance(text, str):
            raise LLMError(
                "bad_response", f"scripted response #{used + 1} returned {type(text).__name__}, not text"
            )
        return Completion(text=text, model=self._model_id, seconds=time.perf_counter() - start)
