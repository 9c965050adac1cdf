"""The torch device a computation runs on: the GPU when torch sees one, else the CPU."""

from __future__ import annotations


def torch_device(name: str = "auto"):
    """``auto`` -> ``cuda`` when available else ``cpu``; any other name is passed to torch."""
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)
