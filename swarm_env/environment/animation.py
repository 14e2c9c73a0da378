"""Episode animations: the ``render_mode="rgb_array"`` frames of an episode as a GIF or an MP4.

A final-state picture hides how a network got there (routes changing, relays moving); an
animation shows it. GIF needs only Pillow (installed with matplotlib); MP4 needs ``ffmpeg`` on the
PATH, which is not a Python dependency, so it is checked before an episode is run for it. Files are
written atomically with the user's umask (`swarm_env.files`).
"""

from __future__ import annotations

import itertools
import shutil
import subprocess
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from swarm_env.errors import SwarmEnvError
from swarm_env.files import atomic_path

FORMATS = (".gif", ".mp4")


def check_animation_path(path: str | Path, field: str = "animation path") -> Path:
    """The path if its format can be written here, else a `SwarmEnvError` naming the allowed endings."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise SwarmEnvError(f"{field}: got {str(path)!r}; allowed: a file ending in {' or '.join(FORMATS)}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise SwarmEnvError(f"{field}: got {str(path)!r}; allowed here: a .gif file (.mp4 needs ffmpeg on the PATH, "
                            "which this machine lacks)")
    if path.is_dir():
        raise SwarmEnvError(f"{field}: got {str(path)!r}, a folder; allowed: a file path")
    return path


def save_animation(frames: Iterable[np.ndarray], path: str | Path, fps: float = 4.0) -> int:
    """Write (H, W, 3) uint8 frames as an animation at ``fps`` frames per second; return the frame count.

    Every frame must have the first frame's size (the env's renderer draws on a fixed-size figure).
    """
    path = check_animation_path(path)
    if not np.isfinite(fps) or fps <= 0:
        raise SwarmEnvError(f"fps: got {fps}; allowed: a number of frames per second > 0")
    if path.suffix.lower() == ".gif":
        return _save_gif(frames, path, fps)
    return _save_mp4(frames, path, fps)


def _checked(frames: Iterable[np.ndarray]) -> Iterable[np.ndarray]:
    shape = None
    for i, frame in enumerate(frames):
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise SwarmEnvError(f"frames[{i}]: got an array of {frame.dtype} {frame.shape}; allowed: (H, W, 3) uint8")
        if shape is not None and frame.shape != shape:
            raise SwarmEnvError(f"frames[{i}]: got shape {frame.shape}; allowed: the first frame's {shape}")
        shape = frame.shape
        yield frame


def _save_gif(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    from PIL import Image

    # each frame reduced to a 256-colour palette as it arrives: a third of the memory of RGB frames
    images = [Image.fromarray(f).quantize(colors=256) for f in _checked(frames)]
    if not images:
        raise SwarmEnvError("frames: got none; allowed: at least one frame")
    with atomic_path(path, suffix=".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps),
                       loop=0)
    return len(images)


def _save_mp4(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    frames = iter(_checked(frames))
    first = next(frames, None)
    if first is None:
        raise SwarmEnvError("frames: got none; allowed: at least one frame")
    height, width = first.shape[:2]
    count = 0
    with atomic_path(path, suffix=".mp4") as tmp:
        command = ["ffmpeg", "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s",
                   f"{width}x{height}", "-r", f"{fps:g}", "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                   "-pix_fmt", "yuv420p", str(tmp)]
        with subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as ffmpeg:
            try:
                for frame in itertools.chain([first], frames):
                    ffmpeg.stdin.write(np.ascontiguousarray(frame).tobytes())
                    count += 1
            except BrokenPipeError:  # ffmpeg stopped early: its message follows
                pass
            _, err = ffmpeg.communicate()
        if ffmpeg.returncode != 0:
            raise OSError(f"ffmpeg failed ({ffmpeg.returncode}): {err.decode(errors='replace').strip()}")
    return count
