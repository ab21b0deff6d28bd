"""Where a foundation model's checkpoint lives, and the error when it is not there."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..toolkit import ToolResources


class CheckpointError(FileNotFoundError):
    """A foundation-model backend was chosen but its checkpoint is missing or incomplete."""


def resolve_checkpoint(backend_key: str, given: str | None, resources: ToolResources, subdir: str,
                       needs: Sequence[Sequence[str]], example: str) -> Path:
    """The checkpoint directory of a backend: `given` (absolute, or relative to the resources'
    checkpoint_dir), else `<checkpoint_dir>/<subdir>`. `needs` lists alternatives of file names
    that must all be present (e.g. config and one of two weight formats)."""
    if given:
        path = Path(given).expanduser()
        if not path.is_absolute() and resources.checkpoint_dir is not None:
            path = resources.checkpoint_dir / path
    elif resources.checkpoint_dir is not None:
        path = resources.checkpoint_dir / subdir
    else:
        raise CheckpointError(
            f"backend {backend_key} needs a local checkpoint directory and none was given: set its option "
            f"'checkpoint' (e.g. ToolConfig(options={{'{backend_key}': {{'checkpoint': '/models/{subdir}'}}}})) or "
            f"ToolResources(checkpoint_dir=...) holding '{subdir}/'; it is a copy of {example} downloaded "
            f"elsewhere (no model hub is used)")
    if not path.is_dir():
        raise CheckpointError(f"backend {backend_key}: checkpoint directory {path} does not exist "
                              f"(expected a copy of {example})")
    for alternatives in needs:
        if not any((path / name).is_file() for name in alternatives):
            raise CheckpointError(f"backend {backend_key}: checkpoint directory {path} has no "
                                  f"{' or '.join(alternatives)} (expected a copy of {example})")
    return path


#: Files that make a transformers checkpoint directory.
TRANSFORMERS_FILES = (("config.json",), ("model.safetensors", "pytorch_model.bin", "model.safetensors.index.json"))
