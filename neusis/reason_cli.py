"""`neusis reason` (a program for a description) and `neusis cache` (read, edit and re-import cached programs)."""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mission.descriptions import DescriptionError
from reasoner import ProgramCache, Reasoner, Sandbox, SandboxConfig
from reasoner.cache import CacheEntry, ProgramHealth, read_exported
from reasoner.clients import LLMSettings, make_client
from reasoner.llm import LLMError
from reasoner.program import EOIQuery, Program, ProgramError
from reasoner.prompts import PromptError
from reasoner.validate import validate_program
from mission.descriptions import parse_description
from tools.registry import Registry


def add_llm_options(p: argparse.ArgumentParser, default: str | None = "offline") -> None:
    """The options that choose an LLM client (`--llm` and its settings); `default` None: keep the configuration's."""
    p.add_argument("--llm", choices=["offline", "mock", "openai", "local", "replay"], default=default,
                   help="who writes the program: offline synthesizer, mock LLM, an OpenAI-compatible server, a local "
                        "transformers model, or a recording (default: "
                        + (f"{default})" if default else "the configuration's, offline)"))
    p.add_argument("--model", help="model name for --llm openai")
    p.add_argument("--base-url", help="server URL for --llm openai (else $NEUSIS_LLM_BASE_URL)")
    p.add_argument("--model-path", help="checkpoint directory for --llm local")
    p.add_argument("--replay", help="JSON Lines recording for --llm replay")
    p.add_argument("--record", help="append the LLM's responses to this JSON Lines file")
    p.add_argument("--timeout", type=float, default=60.0, help="LLM request timeout in seconds (default 60)")


def llm_settings(args: argparse.Namespace) -> LLMSettings:
    """The LLM settings the options of `add_llm_options` describe."""
    return LLMSettings(kind=args.llm, model=args.model, base_url=args.base_url, path=args.model_path,
                       replay=args.replay, record=args.record, timeout_s=args.timeout)


@contextlib.contextmanager
def _sandbox(enabled: bool) -> Iterator[Sandbox | None]:
    if not enabled:
        yield None
        return
    sb = Sandbox(config=SandboxConfig())
    try:
        yield sb
    finally:
        sb.close()


def add_reason_parsers(sub: argparse._SubParsersAction) -> None:
    """Add `reason` and `cache`."""
    p = sub.add_parser("reason", help="the reasoner program for an EOI description",
                       description="Print the program that looks for a described car, and where it came from "
                                   "(cache, LLM, synthesizer). Programs are cached by description shape: "
                                   "'a red SUV' and 'a blue sedan' share one.")
    p.add_argument("description", help='e.g. "a red SUV", "a blue or green sedan", "a car that is not white"')
    add_llm_options(p)
    p.add_argument("--cache-dir", help="program cache folder (else $NEUSIS_CACHE_DIR, else cache/)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    p.add_argument("--no-trial", action="store_true",
                   help="skip the trial run in the sandbox (static validation only)")
    p.add_argument("--max-attempts", type=int, default=3, help="LLM attempts with error feedback (default 3)")
    p.add_argument("--json", action="store_true", help="print a JSON record instead of text")
    p.set_defaults(func=cmd_reason)

    c = sub.add_parser("cache", help="list, show, clear, export or import cached programs",
                       description="The program cache: export writes one editable .py per program; import "
                                   "validates each file (statically and in a sandboxed trial run) before it "
                                   "replaces the cached program.")
    c.add_argument("--cache-dir", help="program cache folder (else $NEUSIS_CACHE_DIR, else cache/)")
    cs = c.add_subparsers(dest="action", required=True, metavar="ACTION")
    cs.add_parser("list", help="one line per program").set_defaults(func=cmd_cache_list)
    show = cs.add_parser("show", help="a program and its provenance")
    show.add_argument("key", help="the key, or a unique prefix of it")
    show.set_defaults(func=cmd_cache_show)
    cs.add_parser("clear", help="remove every program").set_defaults(func=cmd_cache_clear)
    ex = cs.add_parser("export", help="write each program to DIR/<key>.py")
    ex.add_argument("dir")
    ex.set_defaults(func=cmd_cache_export)
    im = cs.add_parser("import", help="validate and store the programs in DIR/*.py (written by export, edited)")
    im.add_argument("dir")
    im.add_argument("--no-trial", action="store_true", help="static validation only")
    im.set_defaults(func=cmd_cache_import)


def _error(msg: str) -> int:
    print(f"neusis: error: {msg}", file=sys.stderr)
    return 2


def cmd_reason(args: argparse.Namespace) -> int:
    registry = Registry.discover()
    try:
        description = parse_description(args.description)
        client = make_client(llm_settings(args), sorted(registry.tools))
        cache = None if args.no_cache else ProgramCache(args.cache_dir)
        with _sandbox(not args.no_trial) as sb:
            checker = (lambda p, q: sb.trial(p, q).error) if sb is not None else None
            reasoner = Reasoner(registry, client, cache, checker=checker, max_attempts=args.max_attempts)
            record = reasoner.program_for(description)
    except (DescriptionError, LLMError, PromptError, ValueError, OSError) as exc:
        return _error(str(exc))
    d = record.description
    info: dict[str, Any] = {"description": d.text, "formula": d.formula_text, "template": d.template,
                            "params": d.params, "words_not_used": list(d.ignored), "key": record.key,
                            "source": record.source, "model": record.model, "from_cache": record.from_cache,
                            "attempts": [{"n": a.n, "source": a.source, "model": a.model, "seconds": round(a.seconds, 3),
                                          "error": a.error} for a in record.attempts],
                            "code": record.program.code}
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    origin = "from the cache" if record.from_cache else f"written by {record.source} ({record.model})"
    print(f"# {d.text!r} -> {d.formula_text}   shape {d.template}, slots {d.params}")
    print(f"# program {record.key}: {origin}")
    for a in record.attempts:
        print(f"#   attempt {a.n} [{a.source} {a.model}, {a.seconds:.2f} s]: {a.error or 'accepted'}")
    if d.ignored:
        print(f"# words not used: {' '.join(d.ignored)}")
    print(record.program.code, end="")
    return 0


def _cache(args: argparse.Namespace) -> ProgramCache:
    return ProgramCache(args.cache_dir)


def _health(h: ProgramHealth) -> str:
    """A cached program's run-time health in a few words: frames, failures (by kind), quarantine."""
    kinds = ",".join(f"{k}:{n}" for k, n in sorted(h.failures.items()))
    failed = f"{h.failed} failed" + (f" ({kinds})" if kinds else "")
    return f"{h.frames} frames, {failed}, lost {h.lost}" + (", QUARANTINED" if h.quarantined else "")


def cmd_cache_list(args: argparse.Namespace) -> int:
    cache = _cache(args)
    entries = list(cache.entries())
    for e in entries:
        print(f"{e.key}  {e.template:<22} {e.source:<11} {e.model:<28} {e.status:<6} {e.created}  {e.description!r}"
              f"  [{_health(e.health)}]")
    quarantined = sum(e.health.quarantined for e in entries)
    print(f"{len(entries)} program(s) in {cache.path}" + (f", {quarantined} quarantined (regenerated at their next "
                                                          "mission)" if quarantined else ""))
    return 0


def cmd_cache_show(args: argparse.Namespace) -> int:
    try:
        e = _cache(args).find(args.key)
    except KeyError as exc:
        return _error(str(exc.args[0]))
    for k, v in e.to_json().items():
        if k not in ("code", "format", "health"):
            print(f"# {k}: {v}")
    print(f"# health: {_health(e.health)}" + (f"; last error: {e.health.last_error}" if e.health.last_error else ""))
    print(e.code, end="")
    return 0


def cmd_cache_clear(args: argparse.Namespace) -> int:
    cache = _cache(args)
    n = cache.clear()
    print(f"removed {n} program(s) from {cache.path}")
    return 0


def cmd_cache_export(args: argparse.Namespace) -> int:
    paths = _cache(args).export(Path(args.dir))
    print(f"wrote {len(paths)} program(s) to {args.dir}")
    return 0


def cmd_cache_import(args: argparse.Namespace) -> int:
    folder = Path(args.dir)
    if not folder.is_dir():
        return _error(f"{folder} is not a directory")
    cache = _cache(args)
    tools = sorted(Registry.discover().tools)
    rejected = 0
    with _sandbox(not args.no_trial) as sb:
        for path in sorted(folder.glob("*.py")):
            try:
                entry = read_exported(path)
            except ValueError as exc:
                print(f"{path.name}: rejected: {exc}")
                rejected += 1
                continue
            problem: ProgramError | None = None
            checked = validate_program(entry.code, tools, entry.entry)
            if isinstance(checked, ProgramError):
                problem = checked
            elif sb is not None:
                query = EOIQuery.from_description("import", parse_description(entry.description))
                problem = sb.trial(Program(entry.code, entry=entry.entry), query).error
            if problem is not None:
                print(f"{path.name}: rejected: {problem}")
                rejected += 1
                continue
            old = cache.get(entry.key)
            changed = old is None or old.code != entry.code
            status = "edited" if changed else entry.status
            # an edited program is a new one: its health starts afresh; an unchanged one keeps the cache's
            health = ProgramHealth() if changed or old is None else old.health
            cache.put(CacheEntry(**{**entry.__dict__, "status": status, "health": health}))
            print(f"{path.name}: {'accepted (edited)' if changed else 'unchanged'}")
    return 1 if rejected else 0
