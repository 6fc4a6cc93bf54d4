"""Pick the torch device: cuda, then mps, then cpu (imports torch only when called)."""

from __future__ import annotations


def pick_device(wanted: str) -> str:
    import torch

    if wanted != "auto":
        if wanted == "cuda" and not torch.cuda.is_available():
            raise RuntimeError("device cuda was asked for but CUDA is not available")
        if wanted == "mps" and not torch.backends.mps.is_available():
            raise RuntimeError("device mps was asked for but MPS is not available")
        return wanted
    if torch.cuda.is_available():
        return "cuda"
    if torch.backends.mps.is_available():
        return "mps"
    return "cpu"
