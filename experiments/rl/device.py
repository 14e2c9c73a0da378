"""The torch device a trainer runs on: ``--device cpu|cuda[:i]``, checked before anything is built."""

from __future__ import annotations


def check_device(device: str) -> str:
    """``device`` when torch can use it; else a ValueError naming ``--device`` and why."""
    import torch

    device = str(device)
    if device == "cpu":
        return device
    if device == "cuda" or device.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"--device: got {device!r}; allowed: cpu (CUDA is not available here: torch "
                             f"{torch.__version__}, {torch.cuda.device_count()} CUDA devices)")
        return device
    raise ValueError(f"--device: got {device!r}; allowed: cpu, cuda, cuda:<index>")
