"""Reading and writing scenario files, with one clear error per bad input."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable

from pydantic import ValidationError

from .checks import check_scenario
from .errors import ScenarioError
from .schema import FORMAT, Scenario


def field_path(loc: tuple[Any, ...]) -> str:
    """('mission', 'aois', 1, 'polygon') -> 'mission.aois[1].polygon'."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(root)"


def _message(err: dict[str, Any]) -> str:
    kind = err["type"]
    if kind == "extra_forbidden":
        return "unknown field"
    if kind == "missing":
        return "required field is missing"
    if kind == "literal_error" and err["loc"] == ("format",):
        return f"unsupported format {err['input']!r}, expected '{FORMAT}'"
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return msg


def _from_validation_error(exc: ValidationError) -> ScenarioError:
    errors = exc.errors()
    first = errors[0]
    loc = tuple(first["loc"])
    return ScenarioError(field_path(loc), _message(first), more=len(errors) - 1)


def parse_scenario(data: Any, source: str | None = None, check: bool = True) -> Scenario:
    """Validate a decoded JSON value as a scenario; raise ScenarioError on the first problem."""
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        err = _from_validation_error(exc)
        raise err.with_source(source) if source else err from None
    if check:
        try:
            check_scenario(scenario)
        except ScenarioError as err:
            raise (err.with_source(source) if source else err) from None
    return scenario


def load_scenario(path: str | os.PathLike[str], check: bool = True) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError("(file)", f"cannot read: {exc.strerror or exc}", source=str(p)) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError("(file)", f"not UTF-8 text (byte {exc.start}): {exc.reason}", source=str(p)) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError("(root)", f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}",
                            source=str(p)) from None
    return parse_scenario(data, source=str(p), check=check)


def scenario_json(scenario: Scenario) -> str:
    """Canonical JSON text of a scenario (stable key order, 2-space indent, final newline)."""
    return json.dumps(scenario.model_dump(mode="json"), indent=2) + "\n"


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], None]) -> Path:
    """Write a file via `write(fh)` into a temporary file beside it, fsync, then rename over `path`:
    readers see the old file or the whole new one, never half of it. Returns the path."""
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a file", str(p))
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; give the file the usual permissions
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write bytes atomically (see `atomic_write`)."""
    return atomic_write(path, lambda fh: fh.write(data))


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file's bytes (hex), read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write UTF-8 text atomically (see `atomic_write`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def save_scenario(scenario: Scenario, path: str | os.PathLike[str]) -> None:
    """Write a scenario file atomically."""
    atomic_write_text(path, scenario_json(scenario))
