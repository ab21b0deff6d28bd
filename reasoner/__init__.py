"""Reasoner: LLM clients, prompt assembly, program synthesis, the program contract, validation, sandbox and cache."""

from .cache import CacheEntry, ProgramCache, cache_dir, cache_key
from .contract import PROGRAM_CONTRACT, ProgramContract, ToolError
from .executor import ExecResult
from .llm import Completion, LLMClient, LLMError, LLMRequest, Message, Usage
from .program import Candidate, EOIQuery, Program, ProgramError
from .prompts import PromptSet, extract_code
from .reasoner import Attempt, ProgramRecord, Reasoner
from .sandbox import Sandbox, WorkerLaunch
from .sandbox_config import SandboxConfig
from .synthesizer import synthesize
from .validate import validate_program

__all__ = [
    "Attempt", "CacheEntry", "Candidate", "Completion", "EOIQuery", "ExecResult", "LLMClient", "LLMError", "LLMRequest",
    "Message", "PROGRAM_CONTRACT", "Program", "ProgramCache", "ProgramContract", "ProgramError", "ProgramRecord",
    "PromptSet", "Reasoner", "Sandbox", "SandboxConfig", "ToolError", "Usage", "WorkerLaunch", "cache_dir",
    "cache_key",
    "extract_code", "synthesize", "validate_program",
]
