"""Foundation-model support: checkpoint resolution, image-text encoders, linear probes, tiny test models.

The backends that use them live in `tools.backends` (clip, openclip, owlvit, sam); heavy libraries
are imported only when such a backend is built.
"""

from .checkpoint import CheckpointError, resolve_checkpoint
from .probe import LinearProbe, ProbeError, fit_linear_probe

__all__ = ["CheckpointError", "LinearProbe", "ProbeError", "fit_linear_probe", "resolve_checkpoint"]
