"""``python -m swarm_env``: bad options stop before the episode with one error line; --animate writes a GIF."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest
import yaml
from PIL import Image

import swarm_env
from swarm_env import __main__ as cli
from swarm_env.environment import animation
from swarm_env.errors import SwarmEnvError


def _error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def no_episode(monkeypatch):
    """Fail the test if an env is built: every check must come before the episode."""
    def refuse(*args, **kwargs):
        raise AssertionError("an episode started despite the bad option")

    monkeypatch.setattr(swarm_env, "parallel_env", refuse)


def test_negative_seed(capsys, no_episode):
    line = _error(capsys, ["--seed", "-1"])
    assert "--seed: got -1; allowed: an integer >= 0" in line


@pytest.mark.parametrize(("argv", "expected"), [
    (["--periods", "0"], "--periods: got 0; allowed: an integer >= 1"),
    (["--fps", "0"], "--fps: got 0.0; allowed:"),
    (["--render", "out.bmp"], "--render: got 'out.bmp'; allowed: a file ending in .png"),
    (["--animate", "out.avi"], "--animate: got 'out.avi'; allowed: a file ending in .gif or .mp4"),
    (["--scenario", "nowhere"], "--scenario: got 'nowhere'; allowed: s1, s1_fdm, s2"),
    (["--physics", "warp"], "argument --physics: invalid choice: 'warp'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_other_bad_options(capsys, no_episode, argv, expected):
    assert expected in _error(capsys, argv)


def test_malformed_yaml_scenario(capsys, no_episode, tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nnodes: [a, b\n  - c: d\n")
    line = _error(capsys, ["--scenario", str(path)])
    assert f"--scenario: {path}:3:" in line and "not valid YAML" in line


def test_bad_role_scenario(capsys, no_episode, tmp_path):
    data = swarm_env.scenarios.get("toy").to_dict()
    data["nodes"][0]["role"] = "pilot"
    path = tmp_path / "bad_role.yml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    line = _error(capsys, ["--scenario", str(path)])
    assert f"{path}:" in line and "nodes[0].role: got 'pilot'; allowed: 'source', 'relay'" in line


def test_mp4_without_ffmpeg_says_so(capsys, no_episode, monkeypatch):
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    assert "a .gif file (.mp4 needs ffmpeg on the PATH" in _error(capsys, ["--animate", "out.mp4"])


def test_animate_writes_one_frame_per_period_plus_the_start(tmp_path, capsys):
    saved = os.umask(0o022)
    try:
        out = tmp_path / "anim" / "toy.gif"
        assert cli.main(["--scenario", "toy", "--periods", "3", "--seed", "1", "--animate", str(out),
                         "--fps", "5"]) == 0
    finally:
        os.umask(saved)
    assert f"wrote {out} (4 frames" in capsys.readouterr().out
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    env = swarm_env.parallel_env("toy", physics="kinematic", render_mode="rgb_array")
    env.reset(seed=1)
    height, width, _ = env.render().shape
    env.close()
    with Image.open(out) as gif:
        assert gif.format == "GIF" and gif.n_frames == 4 and gif.size == (width, height)
        assert gif.info["duration"] == 200  # 5 frames per second
        gif.seek(3)
        last = np.asarray(gif.convert("RGB"))
    assert last.std() > 10  # a drawing, not a blank frame
    assert [p.name for p in out.parent.iterdir()] == ["toy.gif"]  # no temporary file left


def test_save_animation_checks_its_frames(tmp_path):
    frame = np.zeros((10, 12, 3), dtype=np.uint8)
    with pytest.raises(SwarmEnvError, match=r"frames\[1\]: got shape \(10, 11, 3\); allowed: the first frame's"):
        animation.save_animation([frame, frame[:, :11]], tmp_path / "a.gif")
    with pytest.raises(SwarmEnvError, match="frames: got none"):
        animation.save_animation([], tmp_path / "a.gif")
    assert animation.save_animation([frame, frame + 50], tmp_path / "a.gif", fps=2) == 2
    assert not (tmp_path / "a.mp4").exists()


@pytest.mark.skipif(animation.shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_with_ffmpeg(tmp_path):
    frames = [np.full((10, 12, 3), v, dtype=np.uint8) for v in (0, 120, 240)]
    out = tmp_path / "a.mp4"
    assert animation.save_animation(frames, out, fps=3) == 3
    assert out.stat().st_size > 0

