"""Prompt assembly from the template files in `prompts/`: strict placeholders, a content-hash version.

The system template's placeholders are the program contract's prompt fields (`ProgramContract.prompt_fields`):
the tool API, the entry function, the result type and every name a program may use.

Feedback (a rejected program and why) is clipped to `FEEDBACK_CODE_CHARS` / `FEEDBACK_ERROR_CHARS`,
and a conversation keeps only its last `FEEDBACK_ROUNDS` rounds, so no request grows without bound
whatever the LLM answers.
"""

from __future__ import annotations

import hashlib
import string
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mission.descriptions import Description

from .contract import PROGRAM_CONTRACT, ProgramContract
from .llm import Message

#: The folder of the shipped templates and few-shot examples.
PROMPTS_DIR = Path(__file__).resolve().parent.parent / "prompts"
SYSTEM, USER, EXAMPLES = "program_system.txt", "program_user.txt", "examples"
#: At most this much of a rejected reply is sent back to the LLM (the validator's source limit: a
#: longer program cannot pass anyway).
FEEDBACK_CODE_CHARS = 20_000
#: At most this much of the error that rejected it.
FEEDBACK_ERROR_CHARS = 2_000
#: A conversation keeps its first messages and the last this many (program, error) rounds.
FEEDBACK_ROUNDS = 3
_PLACEHOLDERS = {SYSTEM: set(PROGRAM_CONTRACT.prompt_fields()), USER: {"examples", "description", "formula", "template"}}


def _placeholders(text: str) -> tuple[set[str], bool]:
    """The `$name` / `${name}` placeholders of a template, and whether every `$` is one (or `$$`)."""
    found, valid = set(), True
    for m in string.Template.pattern.finditer(text):
        name = m.group("named") or m.group("braced")
        if name:
            found.add(name)
        elif m.group("invalid") is not None:
            valid = False
    return found, valid


class PromptError(ValueError):
    """A template is missing, has an unknown placeholder, or lacks a value for one."""


@dataclass(frozen=True)
class FewShot:
    """A few-shot example program and the description it answers."""

    name: str
    description: str
    code: str


@dataclass(frozen=True)
class PromptSet:
    """The templates and examples of one prompt folder; `version` is their content hash."""

    directory: Path
    system: str
    user: str
    examples: tuple[FewShot, ...]

    @classmethod
    def load(cls, directory: Path = PROMPTS_DIR) -> "PromptSet":
        """Read and check the folder's templates (placeholders known, none missing) and examples."""
        texts = {}
        for name, wanted in _PLACEHOLDERS.items():
            path = directory / name
            if not path.is_file():
                raise PromptError(f"prompt template {path} does not exist")
            text = path.read_text(encoding="utf-8")
            found, valid = _placeholders(text)
            if not valid:
                raise PromptError(f"{path}: a '$' that is not a placeholder (write '$$')")
            unknown, missing = found - wanted, wanted - found
            if unknown or missing:
                raise PromptError(f"{path}: placeholders {sorted(found)}; unknown {sorted(unknown)}, "
                                  f"missing {sorted(missing)} (expected {sorted(wanted)})")
            texts[name] = text
        examples = []
        for path in sorted((directory / EXAMPLES).glob("*.py")):
            code = path.read_text(encoding="utf-8")
            first, _, rest = code.partition("\n")
            if not first.startswith("# description:"):
                raise PromptError(f"{path}: the first line must be '# description: <the description it answers>'")
            examples.append(FewShot(path.stem, first.split(":", 1)[1].strip(), rest))
        return cls(directory, texts[SYSTEM], texts[USER], tuple(examples))

    @property
    def version(self) -> str:
        """Content hash of the templates and examples (part of the program-cache key)."""
        h = hashlib.sha256()
        for part in (self.system, self.user, *(f"{e.name}\0{e.description}\0{e.code}" for e in self.examples)):
            h.update(part.encode())
            h.update(b"\0\0")
        return h.hexdigest()[:16]

    def system_prompt(self, contract: ProgramContract) -> str:
        """The system message: the template filled with the contract."""
        try:
            return string.Template(self.system).substitute(contract.prompt_fields())
        except (KeyError, ValueError) as exc:
            raise PromptError(f"cannot fill the prompt templates in {self.directory}: {exc}") from exc

    def messages(self, description: Description, contract: ProgramContract) -> list[Message]:
        """The chat messages asking for a program for `description` under `contract` (its tools included)."""
        shots = "\n\n".join(f'Description: "{e.description}"\n```python\n{e.code.strip()}\n```' for e in self.examples)
        system = self.system_prompt(contract)
        try:
            user = string.Template(self.user).substitute(examples=shots, description=description.text,
                                                         formula=description.formula_text, template=description.template)
        except (KeyError, ValueError) as exc:
            raise PromptError(f"cannot fill the prompt templates in {self.directory}: {exc}") from exc
        return [Message("system", system), Message("user", user)]


def extract_code(reply: str) -> str:
    """The program in an LLM reply: the first ```python block, else the first ``` block, else the reply."""
    for opener in ("```python", "```py", "```"):
        start = reply.find(opener)
        if start >= 0:
            body = reply[start + len(opener):]
            end = body.find("```")
            return (body if end < 0 else body[:end]).strip("\n") + "\n"
    return reply.strip("\n") + "\n"


def clip(text: str, limit: int) -> str:
    """`text`, or its first `limit` characters and a note of how much was cut."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}\n[... {len(text) - limit} more characters not shown]"


def feedback_round(reply: str, error: str) -> tuple[Message, Message]:
    """A rejected reply (the assistant's turn, as it answered) and the error that rejected it, both clipped."""
    return Message("assistant", clip(reply, FEEDBACK_CODE_CHARS)), Message("user", clip(error, FEEDBACK_ERROR_CHARS))


def fenced(code: str) -> str:
    """A program as an LLM would answer it."""
    return "```python\n" + code.rstrip("\n") + "\n```"


def conversation(first: Sequence[Message], rounds: Sequence[tuple[Message, Message]]) -> tuple[Message, ...]:
    """The request's messages: the first ones, then the last `FEEDBACK_ROUNDS` feedback rounds."""
    kept = list(rounds)[-FEEDBACK_ROUNDS:] if FEEDBACK_ROUNDS > 0 else []
    return (*first, *(m for pair in kept for m in pair))


def runtime_feedback(summary: str, last_error: str | None) -> str:
    """What the LLM is told about a program that passed its checks but failed in missions."""
    last = f" The last error was: {last_error}." if last_error else ""
    return (f"This program passed validation and the trial run, but failed at run time in a mission: it {summary}."
            f"{last} Write a different program that avoids this failure, and answer with the whole program.")
