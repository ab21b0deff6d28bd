"""The program cache (diskcache): programs keyed by description shape, prompt, tool API and model.

A corrupt cache directory is moved aside and rebuilt; a locked one is bypassed for the operation
(a miss, or a program not stored); both warn. Location: the `--cache-dir` option, else the
`NEUSIS_CACHE_DIR` environment variable, else the `cache/` folder of the checkout.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sqlite3
import time
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import diskcache

from mission.io import atomic_write_text

log = logging.getLogger("neusis.reasoner")

#: The default cache folder: `cache/` next to the packages.
DEFAULT_CACHE_DIR = Path(__file__).resolve().parent.parent / "cache"
ENV_VAR = "NEUSIS_CACHE_DIR"
ENTRY_FORMAT = "neusis-program/1"


class CacheWarning(UserWarning):
    """The cache could not be used as asked (corrupt or locked) and the reasoner went on without it."""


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

    def to_json(self) -> dict[str, Any]:
        return {"format": ENTRY_FORMAT, **asdict(self)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "CacheEntry":
        if data.get("format") != ENTRY_FORMAT:
            raise ValueError(f"not a {ENTRY_FORMAT} entry (format {data.get('format')!r})")
        fields = {k: v for k, v in data.items() if k != "format"}
        return cls(**fields)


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
        except sqlite3.DatabaseError as exc:
            if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
                self._warn(f"program cache {self.path} is locked by another process ({exc}); going on without it")
                self._cache = None
                return
            aside = self.path.with_name(f"programs.corrupt-{time.strftime('%Y%m%d-%H%M%S')}")
            self._warn(f"program cache {self.path} is corrupt ({exc}); moved it to {aside} and started a new one")
            if self._cache is not None:
                self._cache.close()
            self.path.rename(aside)
            self._cache = diskcache.Cache(str(self.path), timeout=self.timeout_s)
        except diskcache.Timeout as exc:
            self._warn(f"program cache {self.path} is locked ({exc}); going on without it")
            self._cache = None

    def _guard(self, what: str, default: Any, op: Any) -> Any:
        if self._cache is None:
            return default
        try:
            return op(self._cache)
        except (diskcache.Timeout, sqlite3.OperationalError) as exc:
            self._warn(f"program cache {self.path}: {what} skipped, the cache is locked ({exc})")
            return default
        except sqlite3.DatabaseError as exc:
            self._warn(f"program cache {self.path}: {what} failed ({exc}); rebuilding it")
            self._cache.close()
            self._cache = None
            self._open_fresh()
            return default

    def _open_fresh(self) -> None:
        aside = self.path.with_name(f"programs.corrupt-{time.strftime('%Y%m%d-%H%M%S')}")
        if self.path.exists():
            self.path.rename(aside)
        self._cache = diskcache.Cache(str(self.path), timeout=self.timeout_s)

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
