"""The tools of a sandbox: the toolkit a `ToolConfig` describes, wrapped in the executor that runs programs with it."""

from __future__ import annotations

from tools.registry import Registry
from tools.toolkit import ToolConfig, Toolkit, ToolResources

from .contract import PROGRAM_CONTRACT
from .executor import Executor
from .sandbox_config import SandboxConfig


def build_executor(tools: ToolConfig, resources: ToolResources, config: SandboxConfig) -> Executor:
    """An executor over the configured backends, held to the contract with the toolkit's tool signatures."""
    kit = Toolkit(tools, resources, Registry.discover(extra=tools.modules))
    return Executor(kit.namespace(), config, PROGRAM_CONTRACT.for_registry(kit.registry), kit)
