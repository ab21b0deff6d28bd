"""The reasoner: a program per EOI description, from the cache, an LLM (with execution feedback) or the synthesizer.

Order: parse the description (once: a parsed one is used as it is); look the program up by (shape,
prompt version, contract hash, model);
on a miss ask the LLM, validate the reply and try it against the contract doubles, feeding any
error back up to `max_attempts` times; when the LLM fails or is absent, the offline synthesizer
writes it. Every attempt is logged and returned with the program.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from mission.descriptions import Description, parse_description
from tools.registry import Registry

from .cache import CacheEntry, ProgramCache, cache_key, now_iso
from .contract import PROGRAM_CONTRACT
from .llm import LLMClient, LLMError, LLMRequest, Message
from .program import EOIQuery, Program, ProgramError
from .prompts import PromptSet, extract_code
from .synthesizer import MODEL_ID as SYNTHESIZER_ID
from .synthesizer import synthesize
from .validate import validate_program

log = logging.getLogger("neusis.reasoner")

Checker = Callable[[Program, EOIQuery], ProgramError | None]


@dataclass(frozen=True)
class Attempt:
    """One try at a program: who wrote it, how long it took, and why it was rejected (if it was)."""

    n: int
    source: str
    model: str
    seconds: float
    error: str | None = None
    code: str | None = None
    prompt_tokens: int = 0
    completion_tokens: int = 0


@dataclass(frozen=True)
class ProgramRecord:
    """The program chosen for a description and how it was obtained."""

    description: Description
    program: Program
    key: str
    source: str  # "cache", "llm", "synthesizer", "synthesizer-fallback"
    model: str
    attempts: tuple[Attempt, ...] = field(default_factory=tuple)

    @property
    def from_cache(self) -> bool:
        return self.source == "cache"


class Reasoner:
    """Programs for EOI descriptions; see the module docstring for the order of sources."""

    def __init__(self, registry: Registry, llm: LLMClient | None = None, cache: ProgramCache | None = None,
                 prompts: PromptSet | None = None, checker: Checker | None = None, max_attempts: int = 3) -> None:
        if max_attempts < 1:
            raise ValueError(f"max_attempts must be at least 1, got {max_attempts}")
        self.registry = registry
        self.contract = PROGRAM_CONTRACT.for_registry(registry)
        self.llm = llm
        self.cache = cache
        self.prompts = prompts or PromptSet.load()
        self.checker = checker
        self.max_attempts = max_attempts
        self.tools = self.contract.tool_names
        self._api_hash = self.contract.api_hash()

    @property
    def model_id(self) -> str:
        return self.llm.model_id if self.llm is not None else SYNTHESIZER_ID

    def key_for(self, description: Description, model_id: str | None = None) -> str:
        return cache_key(description.template, self.prompts.version, self._api_hash, model_id or self.model_id)

    def check(self, program: Program, query: EOIQuery) -> ProgramError | None:
        """Static validation, then the trial run (when a checker is configured)."""
        checked = validate_program(program.code, self.tools, program.entry, self.contract)
        if isinstance(checked, ProgramError):
            return checked
        return self.checker(program, query) if self.checker is not None else None

    def program_for(self, description: str | Description, eoi_id: str = "eoi") -> ProgramRecord:
        """The program for a description (text or parsed)."""
        d = parse_description(description) if isinstance(description, str) else description
        query = EOIQuery.from_description(eoi_id, d)
        key = self.key_for(d)
        hit = self._from_cache(key, d, query)
        if hit is not None:
            return hit
        attempts: list[Attempt] = []
        if self.llm is not None:
            record = self._ask_llm(d, query, key, attempts)
            if record is not None:
                return record
        return self._synthesize(d, query, attempts, fallback=self.llm is not None)

    # ------------------------------------------------------------------------------ sources
    def _from_cache(self, key: str, d: Description, query: EOIQuery) -> ProgramRecord | None:
        if self.cache is None:
            return None
        entry = self.cache.get(key)
        if entry is None:
            log.info("program cache miss for %r (key %s)", d.text, key)
            return None
        program = Program(entry.code, source="cache", entry=entry.entry,
                          provenance={"model": entry.model, "created": entry.created, "attempts": entry.attempts,
                                      "status": entry.status, "written_by": entry.source})
        error = self.check(program, query)
        if error is not None:
            log.warning("cached program %s for %r no longer passes (%s); regenerating", key, d.text, error)
            return None
        log.info("program cache hit for %r (key %s, written by %s)", d.text, key, entry.model)
        return ProgramRecord(d, program, key, "cache", entry.model)

    def _store(self, key: str, d: Description, program: Program, model: str, source: str, attempts: int) -> None:
        if self.cache is None:
            return
        self.cache.put(CacheEntry(key=key, template=d.template, description=d.text, code=program.code,
                                  entry=program.entry, model=model, prompt_version=self.prompts.version,
                                  api_hash=self._api_hash, source=source, attempts=attempts,
                                  created=now_iso()))

    def _ask_llm(self, d: Description, query: EOIQuery, key: str, attempts: list[Attempt]) -> ProgramRecord | None:
        assert self.llm is not None
        messages: tuple[Message, ...] = tuple(self.prompts.messages(d, self.contract))
        for n in range(1, self.max_attempts + 1):
            t0 = time.perf_counter()
            try:
                reply = self.llm.complete(LLMRequest(messages, d))
            except LLMError as exc:
                attempts.append(Attempt(n, "llm", self.model_id, time.perf_counter() - t0, f"llm {exc.kind}: {exc}"))
                log.warning("LLM %s failed for %r: %s; falling back to the synthesizer", self.model_id, d.text, exc)
                return None
            code = extract_code(reply.text)
            program = Program(code, source="llm", provenance={"model": reply.model})
            error = self.check(program, query)
            attempts.append(Attempt(n, "llm", reply.model, time.perf_counter() - t0, None if error is None else str(error),
                                    code, reply.usage.prompt_tokens, reply.usage.completion_tokens))
            if error is None:
                log.info("LLM %s wrote a program for %r in %d attempt(s)", self.model_id, d.text, n)
                self._store(key, d, program, self.model_id, "llm", n)
                return ProgramRecord(d, replace(program, provenance={"model": reply.model, "attempts": n}), key,
                                     "llm", self.model_id, tuple(attempts))
            log.info("attempt %d for %r rejected: %s", n, d.text, error)
            messages = (*messages, Message("assistant", reply.text), Message("user", error.feedback()))
        log.warning("LLM %s gave no valid program for %r in %d attempts; falling back to the synthesizer",
                    self.model_id, d.text, self.max_attempts)
        return None

    def _synthesize(self, d: Description, query: EOIQuery, attempts: list[Attempt], fallback: bool) -> ProgramRecord:
        t0 = time.perf_counter()
        program = synthesize(d, self.tools)
        error = self.check(program, query)
        attempts.append(Attempt(len(attempts) + 1, "synthesizer", SYNTHESIZER_ID, time.perf_counter() - t0,
                                None if error is None else str(error), program.code))
        if error is not None:  # the synthesizer's programs are tested; this means a broken tool registry
            raise RuntimeError(f"the synthesizer's program for {d.text!r} does not pass: {error}")
        key = self.key_for(d, SYNTHESIZER_ID)
        if not fallback:
            self._store(key, d, program, SYNTHESIZER_ID, "synthesizer", 1)
        return ProgramRecord(d, program, key, "synthesizer-fallback" if fallback else "synthesizer", SYNTHESIZER_ID,
                             tuple(attempts))

    def programs_for(self, descriptions: Sequence[tuple[str, str]]) -> dict[str, ProgramRecord]:
        """Programs for (eoi_id, description) pairs."""
        return {eoi: self.program_for(text, eoi) for eoi, text in descriptions}
