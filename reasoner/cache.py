"""The program cache (diskcache): programs keyed by description shape, prompt, tool API and model.

A corrupt cache directory is moved aside and rebuilt; a locked one is bypassed for the operation
(a miss, or a program not stored); one that cannot be created or written (permissions, a read-only
file system) is not used at all; each warns. Location: the `--cache-dir` option, else the
`NEUSIS_CACHE_DIR` environment variable, else the `cache/` folder of the checkout.

Each entry also keeps its program's run-time health, summed over the missions that ran it
(`ProgramHealth`); a program that lost most of its frames is quarantined: the reasoner no longer
serves it and asks for a new one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sqlite3
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import diskcache

from mission.io import atomic_write_text

log = logging.getLogger("neusis.reasoner")

#: The default cache folder: `cache/` next to the packages.
DEFAULT_CACHE_DIR = Path(__file__).resolve().parent.parent / "cache"
ENV_VAR = "NEUSIS_CACHE_DIR"
ENTRY_FORMAT = "neusis-program/1"

#: A program is quarantined when it lost more than this fraction of its frames ...
QUARANTINE_LOST_FRACTION = 0.5
#: ... counted over at least this many frames (fewer are not evidence).
QUARANTINE_MIN_FRAMES = 3
#: A program's last run-time error is kept up to this many characters.
HEALTH_ERROR_CHARS = 500


class CacheWarning(UserWarning):
    """The cache could not be used as asked (corrupt, locked, not writable) and the reasoner went on without it."""


@dataclass(frozen=True)
class ProgramRun:
    """How one program did for one EOI in one mission (what GRiD counted).

    `frames`: frames on which the EOI was processed while this program was its choice; `ran`: those
    on which the program itself ran (GRiD replaces a program by its fallback at its first failure, so
    the frames after it are lost to the program without running it); `failures`: failed runs (and
    a failure to load) by error kind."""

    key: str
    digest: str
    frames: int = 0
    ran: int = 0
    failures: Mapping[str, int] = field(default_factory=dict)
    last_error: str | None = None

    @property
    def failed(self) -> int:
        return sum(self.failures.values())


@dataclass(frozen=True)
class ProgramHealth:
    """A cached program's run-time health, summed over the missions that ran it.

    A frame is lost when the program did not deliver on it: it failed, or it had been replaced by the
    fallback after failing earlier. `quarantined` is set once `lost / frames` exceeds
    `QUARANTINE_LOST_FRACTION` over at least `QUARANTINE_MIN_FRAMES` frames, and stays set."""

    missions: int = 0
    frames: int = 0
    ran: int = 0
    failures: dict[str, int] = field(default_factory=dict)
    last_error: str | None = None
    quarantined: bool = False

    @property
    def failed(self) -> int:
        return sum(self.failures.values())

    @property
    def lost(self) -> int:
        """Frames the program did not deliver (failed, or replaced after failing)."""
        return min(self.frames, self.frames - self.ran + self.failed)

    def add(self, runs: list[ProgramRun]) -> "ProgramHealth":
        """The health after one more mission that ran the program (for one EOI or several)."""
        failures = dict(self.failures)
        for r in runs:
            for kind, n in r.failures.items():
                failures[kind] = failures.get(kind, 0) + n
        last = next((r.last_error for r in reversed(runs) if r.last_error), self.last_error)
        h = ProgramHealth(self.missions + 1, self.frames + sum(r.frames for r in runs),
                          self.ran + sum(r.ran for r in runs), failures, last, self.quarantined)
        return replace(h, quarantined=h.quarantined or h.should_quarantine())

    def should_quarantine(self) -> bool:
        return self.frames >= QUARANTINE_MIN_FRAMES and self.lost > QUARANTINE_LOST_FRACTION * self.frames

    def summary(self) -> str:
        """e.g. "lost 5 of 5 frames (timeout 1) in 1 mission(s)"."""
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(self.failures.items()))
        return (f"lost {self.lost} of {self.frames} frames" + (f" ({kinds})" if kinds else "")
                + f" in {self.missions} mission(s)")

    @classmethod
    def from_json(cls, data: Any) -> "ProgramHealth":
        if not isinstance(data, dict):
            raise TypeError(f"health must be an object, got {type(data).__name__}")
        failures = data.get("failures", {})
        if not isinstance(failures, dict):
            raise TypeError("health.failures must be an object")
        return cls(int(data.get("missions", 0)), int(data.get("frames", 0)), int(data.get("ran", 0)),
                   {str(k): int(v) for k, v in failures.items()}, data.get("last_error"),
                   bool(data.get("quarantined", False)))


def cache_dir(option: str | Path | None = None) -> Path:
    """The cache location: the option, else $NEUSIS_CACHE_DIR, else `cache/`."""
    if option:
        return Path(option).expanduser()
    env = os.environ.get(ENV_VAR)
    return Path(env).expanduser() if env else DEFAULT_CACHE_DIR


def cache_key(template: str, prompt_version: str, api_hash: str, model_id: str) -> str:
    """The cache key of a program: hash of the description shape, prompt version, API hash and model."""
    raw = json.dumps([template, prompt_version, api_hash, model_id])
    return hashlib.sha256(raw.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class CacheEntry:
    """A cached program with its provenance and validation status."""

    key: str
    template: str
    description: str
    code: str
    entry: str
    model: str
    prompt_version: str
    api_hash: str
    source: str
    attempts: int
    status: Literal["valid", "edited"] = "valid"
    created: str = ""
    health: ProgramHealth = field(default_factory=ProgramHealth)
    """Run-time health; entries written before it was recorded load with an empty one."""

    @property
    def digest(self) -> str:
        """The program's digest (as `Program.digest`)."""
        return hashlib.sha256(self.code.encode()).hexdigest()[:16]

    def to_json(self) -> dict[str, Any]:
        return {"format": ENTRY_FORMAT, **asdict(self)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "CacheEntry":
        if data.get("format") != ENTRY_FORMAT:
            raise ValueError(f"not a {ENTRY_FORMAT} entry (format {data.get('format')!r})")
        fields = {k: v for k, v in data.items() if k != "format"}
        if "health" in fields:
            fields["health"] = ProgramHealth.from_json(fields["health"])
        return cls(**fields)


def _unusable(exc: sqlite3.OperationalError) -> str:
    """Why sqlite could not use the cache, in words (locked, read-only, cannot open)."""
    text = str(exc)
    if "locked" in text:
        return f"is locked by another process ({text})"
    if "readonly" in text or "read-only" in text:
        return f"is read-only ({text})"
    return f"cannot be used ({text})"


def _writable(folder: Path) -> bool:
    """Whether this process may create and rename entries in `folder` (by its effective ids, where they count)."""
    return os.access(folder, os.W_OK | os.X_OK, effective_ids=os.access in os.supports_effective_ids)


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


class ProgramCache:
    """Programs on disk in `<directory>/programs/`, shared by every mission that uses the directory."""

    def __init__(self, directory: str | Path | None = None, timeout_s: float = 2.0) -> None:
        self.directory = cache_dir(directory)
        self.path = self.directory / "programs"
        self.timeout_s = timeout_s
        self._cache: diskcache.Cache | None = None
        self._open()

    def _warn(self, message: str) -> None:
        log.warning(message)
        warnings.warn(message, CacheWarning, stacklevel=3)

    def _open(self) -> None:
        try:
            self._cache = diskcache.Cache(str(self.path), timeout=self.timeout_s)
            len(self._cache)  # touches the database: a corrupt file fails here
        except diskcache.Timeout as exc:
            self._without(f"is locked ({exc})")
        except sqlite3.OperationalError as exc:  # locked, read-only, cannot open: not corruption
            self._without(_unusable(exc))
        except sqlite3.DatabaseError as exc:  # "file is not a database", "malformed": corrupt
            self._close_quietly()
            self._move_aside_and_reopen(f"is corrupt ({exc})")
        except OSError as exc:  # cannot create the folder or the database file
            self._without(f"cannot be created or opened ({type(exc).__name__}: {exc})")

    def _without(self, why: str) -> None:
        """Go on without a cache, saying why."""
        self._close_quietly()
        self._warn(f"program cache {self.path} {why}; going on without a program cache")

    def _close_quietly(self) -> None:
        if self._cache is not None:
            try:
                self._cache.close()
            except (sqlite3.Error, OSError):
                pass
        self._cache = None

    def _move_aside_and_reopen(self, why: str) -> None:
        """Move a corrupt cache aside and start a new one; without a cache when that is not possible."""
        aside = self.path.with_name(f"programs.corrupt-{time.strftime('%Y%m%d-%H%M%S')}")
        if not _writable(self.directory):
            self._without(f"{why} and {self.directory} is not writable, so it cannot be moved aside")
            return
        try:
            if self.path.exists():
                self.path.rename(aside)
            self._cache = diskcache.Cache(str(self.path), timeout=self.timeout_s)
        except (OSError, sqlite3.Error, diskcache.Timeout) as exc:
            self._without(f"{why}, and moving it aside to {aside} failed ({type(exc).__name__}: {exc})")
            return
        self._warn(f"program cache {self.path} {why}; moved it to {aside} and started a new one")

    def _guard(self, what: str, default: Any, op: Any) -> Any:
        if self._cache is None:
            return default
        try:
            return op(self._cache)
        except diskcache.Timeout as exc:
            self._warn(f"program cache {self.path}: {what} skipped, the cache is locked ({exc})")
            return default
        except sqlite3.OperationalError as exc:
            self._warn(f"program cache {self.path}: {what} skipped, the cache {_unusable(exc)}")
            return default
        except sqlite3.DatabaseError as exc:
            self._close_quietly()
            self._move_aside_and_reopen(f"failed its {what} ({exc})")
            return default
        except OSError as exc:  # a value file that cannot be written or read
            self._warn(f"program cache {self.path}: {what} skipped ({type(exc).__name__}: {exc})")
            return default

    @property
    def available(self) -> bool:
        return self._cache is not None

    def get(self, key: str) -> CacheEntry | None:
        """The entry under `key`, or None (also when it cannot be read)."""
        raw = self._guard("lookup", None, lambda c: c.get(key))
        if raw is None:
            return None
        try:
            return CacheEntry.from_json(json.loads(raw))
        except (ValueError, TypeError) as exc:
            self._warn(f"program cache {self.path}: entry {key} is unreadable ({exc}); ignoring it")
            return None

    def put(self, entry: CacheEntry) -> bool:
        """Store an entry; False when the cache could not take it."""
        entry = entry if entry.created else replace(entry, created=now_iso())
        return bool(self._guard("store", False, lambda c: c.set(entry.key, json.dumps(entry.to_json())) or True))

    def record_health(self, key: str, runs: list[ProgramRun]) -> CacheEntry | None:
        """Add one mission's runs of the program under `key` to its health (one read-modify-write); runs of
        another program (the entry was replaced meanwhile) are ignored. The updated entry, or None."""
        def update(c: diskcache.Cache) -> CacheEntry | None:
            with c.transact():
                raw = c.get(key)
                if raw is None:
                    return None
                try:
                    entry = CacheEntry.from_json(json.loads(raw))
                except (ValueError, TypeError):
                    return None
                mine = [r for r in runs if r.digest == entry.digest]
                if not mine:
                    return None
                entry = replace(entry, health=entry.health.add(mine))
                c.set(key, json.dumps(entry.to_json()))
                return entry

        return self._guard("health update", None, update) if runs else None

    def delete(self, key: str) -> bool:
        return bool(self._guard("delete", False, lambda c: c.delete(key)))

    def keys(self) -> list[str]:
        return sorted(self._guard("listing", [], lambda c: list(c.iterkeys())))

    def entries(self) -> Iterator[CacheEntry]:
        for k in self.keys():
            e = self.get(k)
            if e is not None:
                yield e

    def find(self, prefix: str) -> CacheEntry:
        """The entry whose key starts with `prefix` (KeyError when none or several)."""
        hits = [k for k in self.keys() if k.startswith(prefix)]
        if len(hits) != 1:
            raise KeyError(f"no program with key {prefix!r}" if not hits else
                           f"key prefix {prefix!r} is ambiguous: {', '.join(hits)}")
        entry = self.get(hits[0])
        if entry is None:
            raise KeyError(f"program {hits[0]} cannot be read")
        return entry

    def clear(self) -> int:
        return int(self._guard("clear", 0, lambda c: c.clear()))

    def close(self) -> None:
        if self._cache is not None:
            self._cache.close()

    def export(self, out: Path) -> list[Path]:
        """Write each program as `<key>.py` with its metadata in a header comment (for reading and editing)."""
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for e in self.entries():
            meta = {k: v for k, v in e.to_json().items() if k != "code"}
            header = "# neusis-program " + json.dumps(meta, sort_keys=True) + "\n"
            path = out / f"{e.key}.py"
            atomic_write_text(path, header + e.code)
            paths.append(path)
        return paths


def read_exported(path: Path) -> CacheEntry:
    """An entry from a file written by `ProgramCache.export` (possibly edited)."""
    text = path.read_text(encoding="utf-8")
    first, _, code = text.partition("\n")
    if not first.startswith("# neusis-program "):
        raise ValueError(f"{path}: the first line must be the '# neusis-program {{...}}' header written by export")
    try:
        meta = json.loads(first[len("# neusis-program "):])
        return CacheEntry.from_json({**meta, "code": code})
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: bad header ({exc})") from exc
