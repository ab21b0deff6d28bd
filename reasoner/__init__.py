"""Reasoner: LLM clients, prompt assembly, program synthesis, validation, sandbox and program cache."""

from .cache import CacheEntry, ProgramCache, cache_dir, cache_key
from .llm import Completion, LLMClient, LLMError, Message, Usage
from .program import Candidate, EOIQuery, Program, ProgramError
from .prompts import PromptSet, extract_code
from .reasoner import Attempt, ProgramRecord, Reasoner
from .sandbox import ExecResult, Sandbox, SandboxConfig, ToolError
from .synthesizer import synthesize
from .validate import validate_program

__all__ = [
    "Attempt", "CacheEntry", "Candidate", "Completion", "EOIQuery", "ExecResult", "LLMClient", "LLMError", "Message",
    "Program", "ProgramCache", "ProgramError", "ProgramRecord", "PromptSet", "Reasoner", "Sandbox", "SandboxConfig",
    "ToolError", "Usage", "cache_dir", "cache_key", "extract_code", "synthesize", "validate_program",
]
