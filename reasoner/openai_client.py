"""An LLMClient for any OpenAI-compatible chat-completions server (OpenAI, vLLM, llama.cpp, Ollama, ...).

Every wait can be interrupted: the HTTP request runs in a helper thread while the calling thread
waits for it in slices of `WAIT_SLICE_S` (so a KeyboardInterrupt raised in the calling thread, e.g.
by a mission's stop, gets through at once), the whole request is bounded by `timeout_s` (plus
`DEADLINE_GRACE_S`), whatever the server trickles, and retry back-offs sleep in the same slices.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import openai
from pydantic import BaseModel, ConfigDict, Field

from .llm import Completion, LLMError, LLMRequest, Message, Usage

BASE_URL_ENV = "NEUSIS_LLM_BASE_URL"
API_KEY_ENVS = ("NEUSIS_LLM_API_KEY", "OPENAI_API_KEY")
OPENAI_DEFAULT_BASE_URL = "https://api.openai.com/v1"
MAX_RETRY_AFTER_S = 30.0  # a server's Retry-After is honoured up to this many seconds
#: Waits (for a reply, between retries) look up this often, so an interrupt gets through within it.
WAIT_SLICE_S = 0.1
#: A whole request may take `timeout_s` plus this before it counts as timed out (the SDK's own
#: timeout bounds each connect and read, not the request).
DEADLINE_GRACE_S = 1.0
_PLACEHOLDER_KEY = "not-needed"  # local servers accept any key


class OpenAIConfig(BaseModel):
    """Settings for OpenAIClient; base_url and api_key fall back to environment variables."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: str = Field(min_length=1)
    base_url: str | None = None
    api_key: str | None = Field(default=None, repr=False)
    timeout_s: float = Field(default=60.0, gt=0)
    max_retries: int = Field(default=2, ge=0)
    retry_backoff_s: float = Field(default=1.0, ge=0)
    temperature: float = Field(default=0.0, ge=0)
    max_tokens: int = Field(default=1024, ge=1)
    seed: int | None = None

    def resolved_base_url(self, env: Mapping[str, str] | None = None) -> str | None:
        """The configured base URL, else $NEUSIS_LLM_BASE_URL, else None (OpenAI's default)."""
        env = os.environ if env is None else env
        return self.base_url or env.get(BASE_URL_ENV) or None

    def resolved_api_key(self, env: Mapping[str, str] | None = None) -> str:
        """The configured key, else the first set key variable, else a placeholder for a custom base URL."""
        env = os.environ if env is None else env
        if self.api_key:
            return self.api_key
        for name in API_KEY_ENVS:
            if env.get(name):
                return env[name]
        if self.resolved_base_url(env):
            return _PLACEHOLDER_KEY
        raise LLMError(
            "config",
            f"no API key and no base URL for model {self.model!r}: set api_key or {' / '.join(API_KEY_ENVS)} "
            f"for OpenAI, or base_url / {BASE_URL_ENV} for a local OpenAI-compatible server",
        )


def interruptible_sleep(seconds: float) -> None:
    """Sleep in slices of `WAIT_SLICE_S`, so that an interrupt raised in this thread is not held up."""
    end = time.monotonic() + max(seconds, 0.0)
    while (left := end - time.monotonic()) > 0:
        time.sleep(min(left, WAIT_SLICE_S))


class _Deadline(Exception):
    """The request did not finish within its deadline."""


def call_with_deadline(fn: Callable[[], Any], deadline_s: float) -> Any:
    """`fn()` in a helper thread, waited for in slices of `WAIT_SLICE_S`: its result or exception;
    `_Deadline` when it runs past `deadline_s` (the thread is left to end on its own; it is a daemon)."""
    box: dict[str, Any] = {}
    done = threading.Event()

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the waiting thread, which re-raises it
            box["error"] = exc
        finally:
            done.set()

    threading.Thread(target=run, name="neusis-llm-request", daemon=True).start()
    end = time.monotonic() + deadline_s
    while not done.wait(WAIT_SLICE_S):
        if time.monotonic() >= end:
            raise _Deadline(f"no reply within {deadline_s:.1f} s")
    if "error" in box:
        raise box["error"]
    return box["value"]


class OpenAIClient:
    """Chat completions over the OpenAI SDK with its own bounded retries (timeout, connection, 429, 5xx).
    `sleep` waits between retries (injectable for tests; by default in interruptible slices)."""

    def __init__(self, config: OpenAIConfig, sleep: Callable[[float], None] = interruptible_sleep) -> None:
        self.config = config
        self._sleep = sleep
        self._base_url = config.resolved_base_url()
        api_key = config.resolved_api_key()
        # Pass OpenAI's URL explicitly: with None the SDK would read $OPENAI_BASE_URL behind model_id's back.
        self._client = openai.OpenAI(
            base_url=self._base_url or OPENAI_DEFAULT_BASE_URL, api_key=api_key, timeout=config.timeout_s, max_retries=0
        )

    @property
    def model_id(self) -> str:
        return f"openai:{self.config.model}@{self._base_url or 'api.openai.com'}"

    def _where(self) -> str:
        return f"model {self.config.model!r} at {self._base_url or 'api.openai.com'}"

    def _request(self, messages: Sequence[Message]) -> Any:
        kwargs: dict[str, Any] = {
            "model": self.config.model,
            "messages": [{"role": m.role, "content": m.content} for m in messages],
            "temperature": self.config.temperature,
            "max_tokens": self.config.max_tokens,
        }
        if self.config.seed is not None:
            kwargs["seed"] = self.config.seed
        return call_with_deadline(lambda: self._client.chat.completions.create(**kwargs),
                                  self.config.timeout_s + DEADLINE_GRACE_S)

    def complete(self, request: LLMRequest) -> Completion:
        """Send the request's messages; retry transient failures up to max_retries times, then raise LLMError."""
        messages = request.messages
        if not messages:
            raise LLMError("config", f"no messages to send to {self._where()}")
        start = time.perf_counter()
        attempts = 0
        while True:
            attempts += 1
            try:
                response = self._request(messages)
            except (openai.APITimeoutError, openai.APIConnectionError, openai.RateLimitError, _Deadline) as exc:
                failure = exc
            except openai.APIStatusError as exc:
                if exc.status_code < 500:
                    raise self._error(exc, attempts) from exc  # 4xx: retrying cannot help
                failure = exc
            except openai.APIResponseValidationError as exc:
                raise LLMError(
                    "bad_response", f"{self._where()} sent a malformed response: {exc.message}", attempts=attempts
                ) from exc
            except json.JSONDecodeError as exc:  # the SDK lets this through for a broken JSON body
                raise LLMError(
                    "bad_response", f"{self._where()} sent a body that is not valid JSON: {exc}", attempts=attempts
                ) from exc
            except openai.OpenAIError as exc:
                raise LLMError(
                    "bad_response", f"{self._where()}: {type(exc).__name__}: {exc}", attempts=attempts
                ) from exc
            else:
                return self._completion(response, attempts, time.perf_counter() - start)
            if attempts > self.config.max_retries:
                raise self._error(failure, attempts) from failure
            self._sleep(self._delay(attempts, failure))

    def _error(self, exc: openai.APIError | _Deadline, attempts: int) -> LLMError:
        """The LLMError for an SDK failure (or a request past its deadline) after `attempts` tries."""
        tries = f" (gave up after {attempts} attempts)" if attempts > 1 else ""
        if isinstance(exc, (openai.APITimeoutError, _Deadline)):  # a subclass of APIConnectionError: test it first
            return LLMError(
                "timeout", f"{self._where()} did not answer within {self.config.timeout_s} s{tries}", attempts=attempts
            )
        if isinstance(exc, openai.APIConnectionError):
            reason = exc.__cause__ or exc  # the SDK's message is just "Connection error."
            return LLMError("connection", f"cannot reach {self._where()}: {reason}{tries}", attempts=attempts)
        status = getattr(exc, "status_code", None)
        kind = "rate_limit" if status == 429 else "http"
        return LLMError(
            kind, f"{self._where()} answered HTTP {status}: {_server_message(exc)}{tries}",
            status=status, attempts=attempts,
        )

    def _delay(self, attempts: int, exc: Exception) -> float:
        """Seconds to wait before the next try: the server's Retry-After (capped), else exponential backoff."""
        retry_after = _retry_after_s(exc)
        if retry_after is not None:
            return min(retry_after, MAX_RETRY_AFTER_S)
        return self.config.retry_backoff_s * 2 ** (attempts - 1)

    def _completion(self, response: Any, attempts: int, seconds: float) -> Completion:
        if isinstance(response, str):  # the SDK returns the raw text of a non-JSON reply
            raise LLMError(
                "bad_response", f"{self._where()} sent a non-JSON response: {response[:200]!r}", attempts=attempts
            )
        choices = getattr(response, "choices", None)
        if not isinstance(choices, list) or not choices:
            raise LLMError(
                "bad_response",
                f"{self._where()} sent a response without choices: {str(response)[:200]!r}",
                attempts=attempts,
            )
        message = getattr(choices[0], "message", None)
        text = getattr(message, "content", None)
        if not isinstance(text, str) or not text.strip():
            finish = getattr(choices[0], "finish_reason", None)
            raise LLMError(
                "bad_response",
                f"{self._where()} returned empty content (finish_reason={finish!r})",
                attempts=attempts,
            )
        usage = getattr(response, "usage", None)
        model = getattr(response, "model", None)
        return Completion(
            text=text,
            model=model if isinstance(model, str) and model else self.config.model,
            usage=Usage(
                prompt_tokens=int(getattr(usage, "prompt_tokens", 0) or 0),
                completion_tokens=int(getattr(usage, "completion_tokens", 0) or 0),
            ),
            seconds=seconds,
            attempts=attempts,
        )


def _server_message(exc: openai.APIError) -> str:
    """The server's own error message when its body has one, else the SDK's summary."""
    body = exc.body
    if isinstance(body, Mapping):
        message = body.get("message") or body.get("detail") or body.get("error")
        if message:
            return str(message)
    if isinstance(body, str) and body.strip():
        return body.strip()[:500]
    return exc.message


def _retry_after_s(exc: Exception) -> float | None:
    """Seconds from a Retry-After-ms / Retry-After header on an HTTP error, if it has a numeric one."""
    response = getattr(exc, "response", None)
    headers = getattr(response, "headers", None)
    if headers is None:
        return None
    for name, divisor in (("retry-after-ms", 1000.0), ("retry-after", 1.0)):
        value = headers.get(name)
        if value is None:
            continue
        try:
            seconds = float(value) / divisor
        except ValueError:
            continue
        if math.isfinite(seconds) and seconds >= 0:
            return seconds
    return None
