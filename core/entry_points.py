"""Code named rather than imported: registries (model families, pipeline stages) name their parts as
"module:attribute" and load them on first use, so that a process that only reads a registry (the API
validating a job) never imports what the parts need (the stage code, PyTorch)."""

from __future__ import annotations

import importlib
from typing import Any


def load(location: str) -> Any:
    """The attribute at "package.module:attribute"."""
    module, _, attribute = location.partition(":")
    return getattr(importlib.import_module(module), attribute)
