"""Rendering: recorded states and live episodes to GIF/MP4, offscreen (MUJOCO_GL=egl)."""

import argparse

import imageio.v2 as imageio
import numpy as np
import pytest

from adroit_msgs_py.layout import HAND_OBJECT
from adroit_sim_node import render, scenes
from adroit_sim_node.driver import DriverConfig
from adroit_sim_node.mujoco_driver import MujocoDriver


def test_recorded_states_render_to_a_gif(tmp_path):
    driver = MujocoDriver()
    driver.configure(DriverConfig(scene=scenes.scene_config(scenes.ROTATION)))
    driver.activate()
    states = []
    for _ in range(3):
        states.append(driver.read().state(HAND_OBJECT))
        driver.step(25)
    path = tmp_path / "rot.npz"
    np.savez(path, states=np.array(states))
    parser = argparse.ArgumentParser(prog="adroit render")
    render.add_arguments(parser)
    args = parser.parse_args(["--states", str(path), "--scene", "rotation", "--out", str(tmp_path / "a.gif"),
                              "--size", "64", "48"])
    assert render.run(args) == 0
    assert len(imageio.mimread(tmp_path / "a.gif")) == 3


def test_live_episode_renders_to_mp4(tmp_path):
    out = render.render_live(scenes.POSITIONING, tmp_path / "b.mp4", seconds=0.1, policy="random",
                             width=64, height=48)
    assert out.stat().st_size > 0


def test_wrong_state_shape_is_refused(tmp_path):
    with pytest.raises(ValueError, match="expected shape"):
        render.render_states(np.zeros((2, 5)), HAND_OBJECT, scenes.ROTATION, tmp_path / "c.gif")
