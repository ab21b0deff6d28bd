"""An LLMClient running a transformers causal LM from a local checkpoint directory (never the hub)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from .llm import Completion, LLMError, LLMRequest, Message, Usage


class LocalLMConfig(BaseModel):
    """Where the checkpoint is and how to decode (greedy when temperature is 0)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str = Field(min_length=1)
    max_new_tokens: int = Field(default=512, ge=1)
    temperature: float = Field(default=0.0, ge=0)
    device: str = "cpu"


def plain_prompt(messages: Sequence[Message]) -> str:
    """The fallback prompt for tokenizers without a chat template: "role: content" lines, then "assistant:"."""
    return "".join(f"{m.role}: {m.content}\n" for m in messages) + "assistant:"


class LocalLM:
    """A local transformers causal LM (AutoModelForCausalLM + AutoTokenizer, local_files_only)."""

    def __init__(self, config: LocalLMConfig) -> None:
        self.config = config
        path = Path(config.path)
        if not path.is_dir() or not (path / "config.json").is_file():
            what = "does not exist" if not path.exists() else "has no config.json"
            raise LLMError(
                "config",
                f"local model path {config.path!r} {what}; it must be a local transformers checkpoint directory "
                "(config.json, weights and tokenizer files, e.g. written by save_pretrained)",
            )
        import transformers  # lazily: importing it costs seconds

        try:
            self._tokenizer: Any = transformers.AutoTokenizer.from_pretrained(str(path), local_files_only=True)
            self._model: Any = transformers.AutoModelForCausalLM.from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError, KeyError) as exc:
            raise LLMError(
                "config", f"cannot load a transformers causal LM and tokenizer from {config.path!r}: {exc}"
            ) from exc
        self._model.to(config.device)
        self._model.eval()

    @property
    def model_id(self) -> str:
        return f"local:{self.config.path}"

    def _encode(self, messages: Sequence[Message]) -> Any:
        tok = self._tokenizer
        if getattr(tok, "chat_template", None):
            prompt = tok.apply_chat_template(
                [{"role": m.role, "content": m.content} for m in messages],
                add_generation_prompt=True,
                tokenize=False,
            )
            # The template already writes any BOS token; do not add special tokens twice.
            return tok(prompt, return_tensors="pt", add_special_tokens=False)
        return tok(plain_prompt(messages), return_tensors="pt")

    def complete(self, request: LLMRequest) -> Completion:
        """Generate a reply to the request's messages; returns only the newly generated text."""
        import torch

        messages = request.messages
        if not messages:
            raise LLMError("config", f"no messages to send to {self.model_id}")
        start = time.perf_counter()
        inputs = self._encode(messages).to(self.config.device)
        tok = self._tokenizer
        pad_id = tok.pad_token_id if tok.pad_token_id is not None else tok.eos_token_id
        sampling: dict[str, Any] = (
            {"do_sample": True, "temperature": self.config.temperature}
            if self.config.temperature > 0
            else {"do_sample": False}
        )
        with torch.no_grad():
            output = self._model.generate(
                **inputs, max_new_tokens=self.config.max_new_tokens, pad_token_id=pad_id, **sampling
            )
        prompt_len = inputs["input_ids"].shape[1]
        new_tokens = output[0, prompt_len:]
        text = tok.decode(new_tokens, skip_special_tokens=True)
        if not text.strip():
            raise LLMError("bad_response", f"{self.model_id} generated no text ({len(new_tokens)} new tokens)")
        return Completion(
            text=text,
            model=self.model_id,
            usage=Usage(prompt_tokens=int(prompt_len), completion_tokens=int(len(new_tokens))),
            seconds=time.perf_counter() - start,
        )
