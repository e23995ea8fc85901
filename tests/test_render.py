"""rgb_array frames: shape, content, motion."""

import numpy as np

import swarm_env


def test_rgb_array_frames_show_the_swarm_and_change():
    env = swarm_env.parallel_env("paper", render_mode="rgb_array", render_size=(640, 320))
    env.reset(seed=0)
    f0 = env.render()
    assert f0.shape == (320, 640, 3) and f0.dtype == np.uint8
    # Not a blank frame: drones (coloured) and the background (white) are both there.
    assert (f0 == 255).all(axis=2).mean() > 0.3
    assert len(np.unique(f0.reshape(-1, 3), axis=0)) > 5
    for _ in range(60):
        env.step({a: np.zeros(3, np.float32) for a in env.agents})
    f1 = env.render()
    assert not np.array_equal(f0, f1)
    # At t = 6 s obstacle 1 is near the front subgroup: red pixels in the frame.
    red = (f1[..., 0] > 180) & (f1[..., 1] < 90) & (f1[..., 2] < 90)
    assert red.sum() > 10


def test_human_mode_returns_none_headless():
    env = swarm_env.parallel_env("paper", render_mode="human")
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    env.close()  # double close is fine


def test_render_without_mode_warns_and_returns_none(recwarn):
    env = swarm_env.parallel_env()
    env.reset(seed=0)
    assert env.render() is None
    messages = [str(w.message) for w in recwarn]
    assert any("render_mode" in m for m in messages), messages


def test_record_video_end_to_end(tmp_path):
    """Gymnasium's RecordVideo writes a playable video of a whole episode at 1 / Ts fps."""
    import gymnasium as gym
    from _support import require

    require("moviepy")
    imageio_ffmpeg = require("imageio_ffmpeg")
    env = gym.make("swarm_env/Swarm-v0", render_mode="rgb_array", render_size=(320, 160), episode_steps=30, ts=0.05)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape, np.float32))
        steps += 1
        done = term or trunc
    env.close()
    videos = sorted(tmp_path.glob("*.mp4"))
    assert len(videos) == 1, list(tmp_path.iterdir())
    reader = imageio_ffmpeg.read_frames(str(videos[0]))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for f in reader]
    assert meta["fps"] == 20.0  # render_fps = 1 / Ts
    assert tuple(meta["size"]) == (320, 160)
    assert len(frames) == steps + 1  # the reset frame and one per step
    assert not np.array_equal(frames[0], frames[-1]), "the swarm moves in the video"
