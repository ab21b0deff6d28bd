"""The program contract: the system prompt, the validator and the program's globals agree on what a program may use."""

from __future__ import annotations

import builtins
import keyword
import re
import shutil
from pathlib import Path

import pytest

import reasoner
import reasoner.program
import tools.types
from mission.descriptions import parse_description
from reasoner import PROGRAM_CONTRACT, EOIQuery, Program, PromptSet, Sandbox, SandboxConfig, validate_program
from reasoner.prompts import PROMPTS_DIR, PromptError
from reasoner.validate import ValidProgram
from tools.registry import Registry

REGISTRY = Registry.discover()
CONTRACT = PROGRAM_CONTRACT.for_registry(REGISTRY)
TOOLS = sorted(REGISTRY.tools)
LISTS = ("tools", "types", "exceptions", "builtins")


def system_prompt() -> str:
    return PromptSet.load().messages(parse_description("a red SUV"), CONTRACT)[0].content


def listed(system: str) -> dict[str, list[str]]:
    """The names the system prompt lists, by list ("the builtins: abs, all, ...")."""
    found = {m.group(1): m.group(2).split(", ") for m in re.finditer(r"^\s+the (\w+):\s+(.+)$", system, re.M)}
    assert set(found) == set(LISTS), f"the prompt lists {sorted(found)}"
    return found


def accepted(name: str, contract=PROGRAM_CONTRACT) -> bool:
    """Whether the validator lets a program read `name`."""
    code = f"def find_eoi(frame, query):\n    x = {name}\n    return []\n"
    return isinstance(validate_program(code, TOOLS, contract=contract), ValidProgram)


def catches(name: str) -> bool:
    """Whether the validator lets a program catch `name`."""
    code = f"def find_eoi(frame, query):\n    try:\n        pass\n    except {name}:\n        pass\n    return []\n"
    return isinstance(validate_program(code, TOOLS), ValidProgram)


def probe_names() -> set[str]:
    """Names a program might try: every builtin, and the public names of the modules programs deal with."""
    names = set(dir(builtins)) | set(TOOLS)
    for module in (reasoner, reasoner.program, tools.types):
        names |= {n for n in dir(module) if not n.startswith("_")}
    return {n for n in names if n.isidentifier() and not keyword.iskeyword(n)}


def test_the_prompt_lists_exactly_the_names_the_validator_accepts() -> None:
    lists = listed(system_prompt())
    shown = {n for names in lists.values() for n in names}
    assert {"divmod", "frozenset", "pow", "print"} <= set(lists["builtins"])
    assert {"ValueError", "ToolError"} <= set(lists["exceptions"]) and set(lists["tools"]) == set(TOOLS)
    refused_but_listed = sorted(n for n in shown if not accepted(n))
    assert not refused_but_listed, "the prompt offers names the validator refuses"
    accepted_not_listed = sorted(n for n in probe_names() if accepted(n) and n not in shown)
    assert not accepted_not_listed, "the validator accepts names the prompt does not list"
    assert {"open", "type", "getattr", "Box", "EOIQuery"}.isdisjoint(shown)


def test_a_program_may_catch_exactly_the_listed_exceptions() -> None:
    shown = listed(system_prompt())["exceptions"]
    assert all(catches(name) for name in shown)
    others = [n for n in dir(builtins) if isinstance(getattr(builtins, n), type)
              and issubclass(getattr(builtins, n), BaseException) and n not in shown]
    assert "BaseException" in others and not any(catches(n) for n in others)


def test_the_prompt_lists_every_forbidden_attribute_and_the_validator_refuses_each() -> None:
    system = system_prompt()
    for attr in CONTRACT.forbidden_attributes:
        assert re.search(rf"(?<![\w]){re.escape(attr)}(?![\w])", system), attr
        code = f"def find_eoi(frame, query):\n    x = frame.{attr}\n    return []\n"
        assert not isinstance(validate_program(code, TOOLS), ValidProgram), attr
    assert accepted("frame.rgb")


def test_the_prompts_entry_line_and_result_are_the_contracts() -> None:
    system = system_prompt()
    [entry] = [line.strip() for line in system.splitlines() if line.strip().startswith("def find_eoi")]
    assert isinstance(validate_program(f"{entry}\n    return []\n", TOOLS), ValidProgram)
    assert not isinstance(validate_program("def find_eoi(frame):\n    return []\n", TOOLS), ValidProgram)
    assert "a list of Candidate" in system
    assert "Candidate(detection, point, colors=None, types=None, track_id=None)" in system


def test_every_listed_name_exists_when_the_program_runs() -> None:
    names = [n for names in listed(system_prompt()).values() for n in names]
    code = "def find_eoi(frame, query):\n    names = [" + ", ".join(names) + "]\n    return []\n"
    with Sandbox(config=SandboxConfig(isolation="none")) as sb:
        result = sb.trial(Program(code), EOIQuery.from_description("e", parse_description("a red SUV")))
    assert result.ok, result.error


def test_a_missing_contract_placeholder_fails_loudly(tmp_path: Path) -> None:
    shutil.copytree(PROMPTS_DIR, tmp_path / "p", ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    system = tmp_path / "p" / "program_system.txt"
    system.write_text(system.read_text().replace("$builtins", "abs, len"))
    with pytest.raises(PromptError, match=r"missing \['builtins'\]"):
        PromptSet.load(tmp_path / "p")


def test_the_cache_keys_api_part_changes_with_the_rules() -> None:
    from dataclasses import replace

    fewer = replace(CONTRACT, builtins=tuple(b for b in CONTRACT.builtins if b != "divmod"))
    assert fewer.api_hash() != CONTRACT.api_hash()
    assert not accepted("divmod", fewer) and accepted("divmod", CONTRACT)
