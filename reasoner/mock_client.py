"""The `mock` LLM client (`--llm mock`): answers like a competent model, with the offline synthesizer's program."""

from __future__ import annotations

from collections.abc import Sequence

from .llm import Completion, LLMError, LLMRequest
from .synthesizer import synthesize

MODEL_ID = "mock"


class MockLLM:
    """Answers every program request with the synthesizer's program for the request's parsed description
    (its structured side: the prompt text is never read), in a code block."""

    def __init__(self, tools: Sequence[str]) -> None:
        self.tools = tuple(tools)

    @property
    def model_id(self) -> str:
        return MODEL_ID

    def complete(self, request: LLMRequest) -> Completion:
        if request.description is None:
            raise LLMError("bad_response", "mock LLM: the request carries no EOI description")
        program = synthesize(request.description, self.tools)
        return Completion(f"Here is the program.\n\n```python\n{program.code}```\n", MODEL_ID)
