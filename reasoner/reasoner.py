"""The reasoner: a program per EOI description, from the cache, an LLM (with execution feedback) or the synthesizer.

Order: parse the description (once: a parsed one is used as it is); look the program up by (shape,
prompt version, contract hash, model);
on a miss ask the LLM, validate the reply and try it against the contract doubles, feeding any
error back up to `max_attempts` times; when the LLM fails or is absent, the offline synthesizer
writes it. Every attempt is logged and returned with the program.

One `Reasoner` serves one mission: it asks once per description shape (a second EOI of the same
shape gets the same program), and once the LLM server has failed (`BREAKER_KINDS`: unreachable,
timing out, refusing, after the client's own retries) it is not asked again: the synthesizer writes
the remaining programs, and that is said once. A cached program that GRiD found failing on most
frames (`ProgramHealth.quarantined`) is a miss: it is regenerated, and the LLM is told why.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from mission.descriptions import Description, parse_description
from tools.registry import Registry

from .cache import CacheEntry, ProgramCache, ProgramRun, cache_key, now_iso
from .contract import PROGRAM_CONTRACT
from .llm import ErrorKind, LLMClient, LLMError, LLMRequest, Message
from .program import EOIQuery, Program, ProgramError
from .prompts import (FEEDBACK_CODE_CHARS, FEEDBACK_ERROR_CHARS, PromptSet, clip, conversation, extract_code,
                      feedback_round, fenced, runtime_feedback)
from .synthesizer import MODEL_ID as SYNTHESIZER_ID
from .synthesizer import synthesize
from .validate import validate_program

log = logging.getLogger("neusis.reasoner")

Checker = Callable[[Program, EOIQuery], ProgramError | None]

#: LLM failures that say the server (or its configuration) is out of order, not one reply: after one
#: of them the reasoner stops asking for the rest of the mission.
BREAKER_KINDS: frozenset[ErrorKind] = frozenset({"timeout", "connection", "rate_limit", "http", "config"})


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
    """Programs for the EOI descriptions of one mission; see the module docstring for the order of sources."""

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
        self._chosen: dict[str, ProgramRecord] = {}  # key -> the record chosen for that shape in this mission
        self._llm_failure: LLMError | None = None  # set when the LLM server failed: it is not asked again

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
        key = self.key_for(d)
        chosen = self._chosen.get(key)
        if chosen is not None:  # one program per shape and mission: asked (or looked up) once
            log.info("program for %r: the one chosen for %r (same shape %s)", d.text, chosen.description.text,
                     d.template)
            return replace(chosen, description=d, attempts=())
        record = self._choose(d, EOIQuery.from_description(eoi_id, d), key)
        self._chosen[key] = record
        return record

    @property
    def llm_failure(self) -> LLMError | None:
        """The failure that made this reasoner stop asking the LLM (None while it still asks)."""
        return self._llm_failure

    def record_health(self, runs: Sequence[ProgramRun]) -> None:
        """Add a mission's run-time health to the cached programs it ran; say which ones are now quarantined."""
        if self.cache is None:
            return
        by_key: dict[str, list[ProgramRun]] = {}
        for r in runs:
            by_key.setdefault(r.key, []).append(r)
        for key, mine in by_key.items():
            entry = self.cache.record_health(key, mine)
            if entry is not None and entry.health.quarantined:
                log.warning("program %s for %r is quarantined: it %s; the next mission asks for a new one",
                            key, entry.description, entry.health.summary())

    def _choose(self, d: Description, query: EOIQuery, key: str) -> ProgramRecord:
        attempts: list[Attempt] = []
        hit, quarantined = self._from_cache(key, d, query, attempts)
        if hit is not None:
            return hit
        if self.llm is not None:
            if self._llm_failure is not None:
                attempts.append(Attempt(len(attempts) + 1, "llm", self.model_id, 0.0,
                                        f"llm not asked: it failed earlier in this mission "
                                        f"({self._llm_failure.kind}: {self._llm_failure})"))
                log.info("LLM %s not asked for %r (it failed earlier); the synthesizer writes it", self.model_id, d.text)
            else:
                record = self._ask_llm(d, query, key, attempts, quarantined)
                if record is not None:
                    return record
        return self._synthesize(d, query, attempts, fallback=self.llm is not None, quarantined=quarantined)

    # ------------------------------------------------------------------------------ sources
    def _from_cache(self, key: str, d: Description, query: EOIQuery,
                    attempts: list[Attempt]) -> tuple[ProgramRecord | None, CacheEntry | None]:
        """A cache hit, or None and the quarantined entry under the key (if that is why it missed)."""
        if self.cache is None:
            return None, None
        entry = self.cache.get(key)
        if entry is None:
            log.info("program cache miss for %r (key %s)", d.text, key)
            return None, None
        if entry.health.quarantined:
            why = f"quarantined: it {entry.health.summary()}"
            attempts.append(Attempt(len(attempts) + 1, "cache", entry.model, 0.0, why, entry.code))
            log.warning("cached program %s for %r is %s; regenerating it", key, d.text, why)
            return None, entry
        program = Program(entry.code, source="cache", entry=entry.entry,
                          provenance={"model": entry.model, "created": entry.created, "attempts": entry.attempts,
                                      "status": entry.status, "written_by": entry.source})
        error = self.check(program, query)
        if error is not None:
            log.warning("cached program %s for %r no longer passes (%s); regenerating", key, d.text, error)
            return None, None
        log.info("program cache hit for %r (key %s, written by %s)", d.text, key, entry.model)
        return ProgramRecord(d, program, key, "cache", entry.model), None

    def _store(self, key: str, d: Description, program: Program, model: str, source: str, attempts: int) -> None:
        if self.cache is None:
            return
        self.cache.put(CacheEntry(key=key, template=d.template, description=d.text, code=program.code,
                                  entry=program.entry, model=model, prompt_version=self.prompts.version,
                                  api_hash=self._api_hash, source=source, attempts=attempts,
                                  created=now_iso()))

    def _ask_llm(self, d: Description, query: EOIQuery, key: str, attempts: list[Attempt],
                 quarantined: CacheEntry | None) -> ProgramRecord | None:
        assert self.llm is not None
        first: tuple[Message, ...] = tuple(self.prompts.messages(d, self.contract))
        rounds: list[tuple[Message, Message]] = []
        if quarantined is not None:  # tell the LLM why its cached program is not used any more
            rounds.append(feedback_round(fenced(quarantined.code),
                                         runtime_feedback(quarantined.health.summary(), quarantined.health.last_error)))
        for n in range(1, self.max_attempts + 1):
            t0 = time.perf_counter()
            try:
                reply = self.llm.complete(LLMRequest(conversation(first, rounds), d))
            except LLMError as exc:
                attempts.append(Attempt(len(attempts) + 1, "llm", self.model_id, time.perf_counter() - t0,
                                        f"llm {exc.kind}: {exc}"))
                if exc.kind in BREAKER_KINDS:
                    self._llm_failure = exc
                    log.warning("LLM %s failed (%s: %s); not asking it again in this mission: the synthesizer "
                                "writes this program and the remaining ones", self.model_id, exc.kind, exc)
                else:
                    log.warning("LLM %s failed for %r: %s; falling back to the synthesizer", self.model_id, d.text, exc)
                return None
            code = extract_code(reply.text)
            program = Program(code, source="llm", provenance={"model": reply.model})
            error = self.check(program, query)
            if error is None and quarantined is not None and code == quarantined.code:
                error = ProgramError("runtime", "Quarantined", "this is the program that was quarantined: it "
                                     f"{quarantined.health.summary()}; write a different one")
            attempts.append(Attempt(len(attempts) + 1, "llm", reply.model, time.perf_counter() - t0,
                                    None if error is None else clip(str(error), FEEDBACK_ERROR_CHARS),
                                    clip(code, FEEDBACK_CODE_CHARS), reply.usage.prompt_tokens,
                                    reply.usage.completion_tokens))
            if error is None:
                log.info("LLM %s wrote a program for %r in %d attempt(s)", self.model_id, d.text, n)
                self._store(key, d, program, self.model_id, "llm", n)
                return ProgramRecord(d, replace(program, provenance={"model": reply.model, "attempts": n}), key,
                                     "llm", self.model_id, tuple(attempts))
            log.info("attempt %d for %r rejected: %s", n, d.text, clip(str(error), FEEDBACK_ERROR_CHARS))
            rounds.append(feedback_round(reply.text, error.feedback()))
        log.warning("LLM %s gave no valid program for %r in %d attempts; falling back to the synthesizer",
                    self.model_id, d.text, self.max_attempts)
        return None

    def _synthesize(self, d: Description, query: EOIQuery, attempts: list[Attempt], fallback: bool,
                    quarantined: CacheEntry | None = None) -> ProgramRecord:
        t0 = time.perf_counter()
        program = synthesize(d, self.tools)
        error = self.check(program, query)
        attempts.append(Attempt(len(attempts) + 1, "synthesizer", SYNTHESIZER_ID, time.perf_counter() - t0,
                                None if error is None else str(error), program.code))
        if error is not None:  # the synthesizer's programs are tested; this means a broken tool registry
            raise RuntimeError(f"the synthesizer's program for {d.text!r} does not pass: {error}")
        key = self.key_for(d, SYNTHESIZER_ID)
        if not fallback and quarantined is not None and quarantined.code == program.code:
            log.warning("the synthesizer wrote the quarantined program for %r again (it has no other); using it",
                        d.text)  # not stored: the entry keeps its health, and its quarantine
        elif not fallback:
            self._store(key, d, program, SYNTHESIZER_ID, "synthesizer", 1)
        return ProgramRecord(d, program, key, "synthesizer-fallback" if fallback else "synthesizer", SYNTHESIZER_ID,
                             tuple(attempts))

    def programs_for(self, descriptions: Sequence[tuple[str, str]]) -> dict[str, ProgramRecord]:
        """Programs for (eoi_id, description) pairs."""
        return {eoi: self.program_for(text, eoi) for eoi, text in descriptions}
