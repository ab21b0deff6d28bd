"""GRiD's per-frame pipeline: each EOI's program on the frame in the sandbox, tool results shared, typed observations out.

A program that fails (validation, error, timeout, memory, wrong return type) is replaced by the
offline synthesizer's program for the rest of the mission, and the fallback runs on the same frame
with the tool results already computed, so no frame is lost.

GRiD counts each EOI program's run-time health (frames, runs, failures by kind: `runs()`); a Grid
made by `for_descriptions` hands it to the reasoner when it closes, which records it in the cache.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from mission.descriptions import Description
from mission.frame import Frame
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from reasoner.cache import HEALTH_ERROR_CHARS, ProgramRun
from reasoner.program import Candidate, EOIQuery, Program, ProgramError
from reasoner.reasoner import ProgramRecord, Reasoner
from reasoner.sandbox import ExecResult, Sandbox
from reasoner.synthesizer import synthesize
from tools.types import Detection, ScoredLabels

from .observations import FrameObservations, Observation, summed_seconds

log = logging.getLogger("neusis.grid")


@dataclass
class EOIProgram:
    """An EOI, the program that looks for it, and the fallback that replaces the program if it fails."""

    eoi_id: str
    description: Description
    program: Program
    fallback: Program
    record: ProgramRecord | None = None
    failed: ProgramError | None = None
    health: "ProgramCounts" = field(default_factory=lambda: ProgramCounts())

    @property
    def query(self) -> EOIQuery:
        return EOIQuery.from_description(self.eoi_id, self.description)


@dataclass
class ProgramCounts:
    """Frames an EOI was processed on, how often its own program ran on them, and its failures by kind."""

    frames: int = 0
    ran: int = 0
    failures: dict[str, int] = field(default_factory=dict)
    last_error: str | None = None

    def failure(self, error: ProgramError) -> None:
        self.failures[error.kind] = self.failures.get(error.kind, 0) + 1
        self.last_error = str(error)[:HEALTH_ERROR_CHARS]


def known_distribution(labels: ScoredLabels | None, vocab: tuple[str, ...]) -> dict[str, float] | None:
    """A distribution restricted to the vocabulary, ready for `match_probability` (None when it names none of it)."""
    if labels is None:
        return None
    kept = {k.lower(): v for k, v in labels.items() if k.lower() in vocab}
    return kept if kept and sum(kept.values()) > 0 else None


class Grid:
    """Runs the mission's EOI programs on frames; `process(frame)` gives the frame's observations."""

    def __init__(self, sandbox: Sandbox, eois: Sequence[EOIProgram],
                 record_health: Callable[[Sequence[ProgramRun]], None] | None = None) -> None:
        if len({e.eoi_id for e in eois}) != len(eois):
            raise ValueError("EOI ids must be unique")
        self.sandbox = sandbox
        self.eois = {e.eoi_id: e for e in eois}
        self._record_health = record_health
        programs = {}
        for e in eois:
            programs[self._key(e.eoi_id, e.program)] = e.program
            programs[self._key(e.eoi_id, e.fallback)] = e.fallback
        errors = sandbox.load(programs)
        for e in eois:
            err = errors.get(self._key(e.eoi_id, e.program))
            if err is not None:
                log.warning("program for %s does not load (%s); using the fallback", e.eoi_id, err)
                e.failed = err
                e.health.failure(err)
            ferr = errors.get(self._key(e.eoi_id, e.fallback))
            if ferr is not None:
                raise RuntimeError(f"the fallback program for {e.eoi_id} does not load: {ferr}")
        self.frames = 0
        self._track_ids: dict[tuple[str, str, int, int], int] = {}  # (eoi, program, worker generation, id) -> id

    @staticmethod
    def _key(eoi_id: str, program: Program) -> str:
        return f"{eoi_id}:{program.digest}"

    @classmethod
    def for_descriptions(cls, descriptions: Sequence[tuple[str, str | Description]], reasoner: Reasoner,
                         sandbox: Sandbox) -> "Grid":
        """Programs for (eoi_id, description) pairs (text, or parsed once by the caller) from the reasoner,
        fallbacks from the synthesizer."""
        eois = []
        for eoi_id, text in descriptions:
            record = reasoner.program_for(text, eoi_id)
            fallback = synthesize(record.description, reasoner.tools)
            eois.append(EOIProgram(eoi_id, record.description, record.program, fallback, record))
        return cls(sandbox, eois, record_health=reasoner.record_health)

    def active(self, eoi_id: str) -> Program:
        """The program that runs for an EOI now (the fallback after a failure)."""
        e = self.eois[eoi_id]
        return e.fallback if e.failed is not None else e.program

    def reset(self) -> None:
        """Forget tool state (tracks) before a new mission."""
        self.sandbox.reset()

    def runs(self) -> list[ProgramRun]:
        """Each EOI program's run-time health so far, under the program's cache key (EOIs without a record:
        none)."""
        return [ProgramRun(e.record.key, e.program.digest, e.health.frames, e.health.ran, dict(e.health.failures),
                           e.health.last_error)
                for e in self.eois.values() if e.record is not None]

    def close(self) -> None:
        """Hand the programs' health to the reasoner (once), then stop the sandbox (its worker process)."""
        record, self._record_health = self._record_health, None
        try:
            if record is not None and self.frames:
                record(self.runs())
        except Exception as exc:  # noqa: BLE001 - health is advice: never lose the mission's end over it
            log.warning("program health not recorded: %s: %s", type(exc).__name__, exc)
        finally:
            self.sandbox.close()

    def __enter__(self) -> "Grid":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _jobs(self) -> list[tuple[str, EOIQuery]]:
        """(program key, query) of every EOI's active program, in EOI order."""
        return [(self._key(i, self.active(i)), self.eois[i].query) for i in self.eois]

    def run_ahead(self, frame: Frame) -> bool:
        """Start every EOI's program on a frame the caller may still take back, and return at once:
        `process(frame)` then collects the results, `discard()` undoes them (see `Sandbox.run_ahead`)."""
        return self.sandbox.run_ahead(frame, self._jobs())

    @property
    def can_prefetch(self) -> bool:
        """Whether `prefetch` would hand a frame to tools that can use it (see `Sandbox.can_prefetch`)."""
        return self.sandbox.can_prefetch

    def prefetch(self, frame: Frame) -> bool:
        """Let the tools start on a frame that `run_ahead` or `process` gets next (see `Sandbox.prefetch`)."""
        return self.sandbox.prefetch(frame)

    def discard(self) -> None:
        """Undo the frame started by `run_ahead`, if it was not processed."""
        self.sandbox.discard()

    def process(self, frame: Frame) -> FrameObservations:
        """Run every EOI's program on the frame; the merged observations, errors and timings."""
        t0 = time.perf_counter()
        self.frames += 1
        ids = list(self.eois)
        results: dict[str, ExecResult] = dict(zip(ids, self.sandbox.run_frame(frame, self._jobs())))
        errors: dict[str, ProgramError] = {}
        switched = []
        for i, r in list(results.items()):
            e = self.eois[i]
            e.health.frames += 1
            if self.active(i).digest == e.program.digest:  # its own program ran (the fallback may be the same)
                e.health.ran += 1
                if r.error is not None:
                    e.health.failure(r.error)
            if r.error is not None and e.failed is None:
                log.warning("program for %s failed on frame %d (%s); switching to the fallback", i, frame.index, r.error)
                errors[i] = r.error
                e.failed = r.error
                switched.append(i)
            elif r.error is not None:
                errors[i] = r.error
        if switched:
            again = self.sandbox.run_frame(frame, [(self._key(i, self.eois[i].fallback), self.eois[i].query)
                                                   for i in switched], same_frame=True)
            for i, r in zip(switched, again):
                seconds = results[i].seconds + r.seconds  # the failed program's tool time counts too
                results[i] = ExecResult(r.candidates, r.error, seconds, r.prints, r.calls,
                                        summed_seconds([results[i].tool_seconds, r.tool_seconds]))
                if r.error is not None:
                    errors[i] = r.error
        obs = self._merge(frame, {i: r.candidates for i, r in results.items() if r.error is None})
        return FrameObservations(frame.index, frame.t, frame.camera, frame.pose, obs, errors, tuple(switched),
                                 time.perf_counter() - t0, {i: r.seconds for i, r in results.items()},
                                 summed_seconds(r.tool_seconds for r in results.values()))

    def _global_track(self, eoi: str, c: Candidate) -> Candidate:
        """The candidate with its track id made unique across programs, fallbacks and worker restarts
        (each program's tracker counts from 1)."""
        if c.track_id is None:
            return c
        key = (eoi, self.active(eoi).digest, self.sandbox.restarts, c.track_id)
        gid = self._track_ids.setdefault(key, len(self._track_ids) + 1)
        return Candidate(c.detection, c.point, c.colors, c.types, gid)

    def _merge(self, frame: Frame, found: Mapping[str, Sequence[Candidate]]) -> tuple[Observation, ...]:
        by_det: dict[Detection, list[tuple[str, Candidate]]] = {}
        for eoi, cands in found.items():
            for c in cands:
                by_det.setdefault(c.detection, []).append((eoi, self._global_track(eoi, c)))
        out = []
        for det, items in by_det.items():
            first = items[0][1]
            colors = next((c.colors for _, c in items if c.colors is not None), None)
            types = next((c.types for _, c in items if c.types is not None), None)
            track = next((c.track_id for _, c in items if c.track_id is not None), None)
            pc, pt = known_distribution(colors, CAR_COLORS), known_distribution(types, CAR_TYPES)
            matches = {eoi: self.eois[eoi].description.match_probability(pc, pt) for eoi in dict(items)}
            out.append(Observation(frame.index, frame.t, det, first.point, colors, types, track, matches,
                                   frame.camera, frame.pose))
        out.sort(key=lambda o: -o.detection.score)
        return tuple(out)
