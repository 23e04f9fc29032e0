"""Offscreen rendering of a recorded trajectory or a live episode to MP4 or GIF.

Uses MuJoCo's offscreen renderer; set ``MUJOCO_GL=egl`` (env.sh does) on
machines without a display. A recorded trajectory is a (T, dim) array of state
vectors in the `HAND` (88) or `HAND_OBJECT` (100) layout: q and the object's
position and rotation vector are read through the layout and drawn (the tube's
roll about its axis is not in the state, as the markers cannot see it).

The ``adroit render`` subcommand (`add_arguments`, `run`)::

    adroit render --states run.npy --scene rotation --out run.mp4
    adroit render --live --scene pickup --seconds 2 --policy random --out live.gif
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import mujoco
import numpy as np

from adroit_msgs_py.geometry import rotvec_to_quat
from adroit_msgs_py.layout import HAND, HAND_OBJECT, N_CYLINDERS, StateLayout
from adroit_msgs_py.timing import CONTROL_PERIOD_S, CONTROL_RATE_HZ, STEPS_PER_PERIOD
from adroit_sim_node import scenes
from adroit_sim_node.model import PALM_BODY
from adroit_sim_node.mujoco_driver import MujocoDriver
from adroit_sim_node.settings import SimSettings, open_driver

os.environ.setdefault("MUJOCO_GL", "egl")


class PalmCamera:
    """A renderer looking at the palm of a driver's model."""

    def __init__(self, driver: MujocoDriver, width: int, height: int):
        self.driver = driver
        self.renderer = mujoco.Renderer(driver.hand.model, height, width)
        self.camera = mujoco.MjvCamera()
        self.camera.distance, self.camera.azimuth, self.camera.elevation = 0.6, 135.0, -25.0

    def frame(self) -> np.ndarray:
        """(height, width, 3) uint8 image of the current state."""
        m, d = self.driver.hand.model, self.driver.data
        mujoco.mj_forward(m, d)
        self.camera.lookat[:] = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, PALM_BODY)]
        self.renderer.update_scene(d, self.camera)
        return self.renderer.render()


def _driver(scene: str, gravity: str) -> MujocoDriver:
    """An active MuJoCo driver of the scene, every other setting at its default."""
    return open_driver(SimSettings(driver="mujoco", scene=scene, gravity=gravity))


def write_video(frames: list[np.ndarray], out: Path, fps: float) -> Path:
    """Write frames to `out` (.mp4 via ffmpeg, .gif via pillow)."""
    import imageio.v2 as imageio  # video writing only: the simulation needs no imageio

    out = Path(out)
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"out: expected a .mp4 or .gif file, got {out.name!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        imageio.mimsave(out, frames, duration=1.0 / fps, loop=0)
    else:
        imageio.mimsave(out, frames, fps=fps, macro_block_size=1)
    return out


def render_states(states: np.ndarray, layout: StateLayout, scene: str, out: Path,
                  gravity: str = scenes.GRAVITY_AGAINST, fps: float = CONTROL_RATE_HZ,
                  width: int = 320, height: int = 240) -> Path:
    """Render recorded states (T, layout.dim) of `scene`; returns the written file."""
    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] != layout.dim:
        raise ValueError(f"states: expected shape (T, {layout.dim}) for layout {layout.name!r}, got {states.shape}")
    driver = _driver(scene, gravity)
    hand, d = driver.hand, driver.data
    if layout.has_object and not hand.has_tube:
        raise ValueError(f"layout {layout.name!r} has an object but scene {scene!r} has none")
    cam = PalmCamera(driver, width, height)
    frames = []
    for x in states:
        d.qpos[hand.qpos_adr] = x[layout.slice("q")]
        if layout.has_object:
            d.qpos[hand.tube_qpos_adr:hand.tube_qpos_adr + 3] = x[layout.slice("obj_pos")]
            d.qpos[hand.tube_qpos_adr + 3:hand.tube_qpos_adr + 7] = rotvec_to_quat(x[layout.slice("obj_rot")])
        frames.append(cam.frame())
    return write_video(frames, out, fps)


def render_live(scene: str, out: Path, seconds: float = 2.0, policy: str = "zero", seed: int = 0,
                gravity: str = scenes.GRAVITY_AGAINST, width: int = 320, height: int = 240) -> Path:
    """Run an episode on the MuJoCo driver with `policy` ("zero" or "random" valves) and render it."""
    if policy not in ("zero", "random"):
        raise ValueError(f"policy: expected 'zero' or 'random', got {policy!r}")
    driver = _driver(scene, gravity)
    rng = np.random.default_rng(seed)
    cam = PalmCamera(driver, width, height)
    frames = [cam.frame()]
    for _ in range(round(seconds / CONTROL_PERIOD_S)):
        driver.write(rng.uniform(-1, 1, N_CYLINDERS) if policy == "random" else np.zeros(N_CYLINDERS))
        driver.step(STEPS_PER_PERIOD)
        frames.append(cam.frame())
    return write_video(frames, out, CONTROL_RATE_HZ)


def load_states(path: Path) -> np.ndarray:
    """(T, dim) states from a .npy file or the ``states`` array of a .npz file."""
    data = np.load(path)
    if isinstance(data, np.lib.npyio.NpzFile):
        if "states" not in data:
            raise ValueError(f"{path}: expected an array named 'states', found {list(data)}")
        return data["states"]
    return data


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``adroit render`` arguments."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--states", type=Path, help="recorded states (.npy (T, dim) or .npz with 'states')")
    source.add_argument("--live", action="store_true", help="run and render a live episode")
    parser.add_argument("--scene", choices=scenes.SCENES, default=scenes.POSITIONING)
    parser.add_argument("--gravity", choices=scenes.GRAVITIES, default=scenes.GRAVITY_AGAINST)
    parser.add_argument("--out", type=Path, required=True, help="output .mp4 or .gif")
    parser.add_argument("--seconds", type=float, default=2.0, help="live episode length, s")
    parser.add_argument("--policy", choices=("zero", "random"), default="zero", help="live valve commands")
    parser.add_argument("--seed", type=int, default=0, help="seed of the live random valve commands")
    parser.add_argument("--size", type=int, nargs=2, default=(320, 240), metavar=("W", "H"),
                        help="frame width and height, pixels")


def run(args: argparse.Namespace) -> int:
    """``adroit render``: write the video and print its path; raises ValueError for a bad argument."""
    width, height = args.size
    if width < 1 or height < 1:
        raise ValueError(f"--size: expected positive width and height, got {width} {height}")
    if args.live:
        out = render_live(args.scene, args.out, args.seconds, args.policy, args.seed, args.gravity, width, height)
    else:
        states = load_states(args.states)
        layout = HAND_OBJECT if states.shape[-1] == HAND_OBJECT.dim else HAND
        out = render_states(states, layout, args.scene, args.out, args.gravity, width=width, height=height)
    print(out)
    return 0
