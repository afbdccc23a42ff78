"""``evoseed render``: an animation of a genotype balancing the double pole.

The episodes run on the readable path (:func:`evoseed.rollouts.reference.run_episode` with
:class:`evoseed.envs.DoublePole` and the config's network), from the initial states ``evoseed test``
uses for the same ``seed`` (``episode_states(seed, TEST, episodes=...)``), so the returns shown are
those of the first episodes ``evoseed test --seed`` scores.

Drawing, in metres: the track from -2.4 to +2.4 m with its limits, the cart (0.5 m x 0.25 m, its
top centre is the hinge of both poles, at height 0), the long and the short pole at their true
lengths (2 x half-length: 1 m and 0.5 m for ErDpole) and angles. An angle is measured from the
upright, positive towards +x: the tip of pole i is at (x + 2 l_i sin theta_i, 2 l_i cos theta_i).
This is the physics' own sign: pushing the cart towards +x (a > 0) makes both angles decrease,
so the poles lag behind, towards -x.

Frames: one environment step is 0.02 s (50 Hz). By default a frame every 2 steps at 25 frames
per second, which plays in real time and halves the size of a GIF (a 1000-step episode makes
501 frames); the first and the last state of every episode are always drawn.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from evoseed.config import load_config
from evoseed.envs.double_pole import DoublePole
from evoseed.envs.physics import PoleConstants
from evoseed.errors import EvoseedError
from evoseed import keys
from evoseed.io.files import OutputError, atomic_output, load_genotype
from evoseed.postevaluate import check_test_episodes
from evoseed.rollouts.reference import run_episode
from evoseed.task import Task, episode_states

__all__ = ["render_episodes", "record_episode", "pole_tips", "frame_indices", "RenderError"]

STEP_SECONDS = 0.02  # one environment step: 2 RK4 sub-steps of 0.01 s
CART_WIDTH, CART_HEIGHT = 0.5, 0.25  # m, drawing only (the physics has a point cart)


class RenderError(EvoseedError):
    """A bad output file type, a missing ffmpeg, no display, or a bad render argument."""


def pole_tips(state, constants: PoleConstants) -> tuple[tuple[float, float], tuple[float, float]]:
    """Tips ((x1, y1), (x2, y2)) in metres of the long and the short pole, hinge at (x, 0).

    ``state`` = [x, x_dot, theta1, theta1_dot, theta2, theta2_dot]; a pole of half-length l
    at angle theta (from upright, positive towards +x) ends at (x + 2 l sin theta, 2 l cos theta).
    """
    x, theta1, theta2 = float(state[0]), float(state[2]), float(state[4])
    length1, length2 = 2 * constants.pole1_half_length, 2 * constants.pole2_half_length
    return ((x + length1 * np.sin(theta1), length1 * np.cos(theta1)),
            (x + length2 * np.sin(theta2), length2 * np.cos(theta2)))


def record_episode(env: DoublePole, network, initial_state, max_steps: int):
    """One episode from ``initial_state``: (states (steps + 1, 6), returns so far (steps + 1,), failed).

    ``network`` holds its parameters already; row 0 is the initial state, row t the state after
    step t, and ``returns[t]`` the return after t steps.
    """
    episode = run_episode(env, network, max_steps, {"options": {"state": initial_state}}, record=True)
    return np.array(episode.states), np.array(episode.returns), episode.terminated


def frame_indices(steps: int, every: int) -> np.ndarray:
    """The steps drawn for an episode of ``steps`` steps: 0, every, 2 every, ..., and always the last."""
    indices = np.arange(0, steps + 1, every)
    if indices[-1] != steps:
        indices = np.append(indices, steps)
    return indices


def _check_suffix(out_file: Path) -> str:
    """'gif' or 'mp4', or a one-line RenderError."""
    from matplotlib import animation

    suffix = out_file.suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            _use_bundled_ffmpeg()
        if not animation.FFMpegWriter.isAvailable():
            raise RenderError(f"{out_file}: writing .mp4 needs ffmpeg, which is not installed "
                              f"(pip install imageio-ffmpeg, or install ffmpeg, or write a .gif instead)")
        return "mp4"
    raise RenderError(f"{out_file}: unknown animation type {out_file.suffix or '(none)'!r} (use .gif or .mp4)")


def _use_bundled_ffmpeg() -> None:
    """Point matplotlib at the ffmpeg binary of the ``imageio-ffmpeg`` wheel (the ``video`` extra),
    when there is no ffmpeg on the PATH."""
    import matplotlib

    try:
        import imageio_ffmpeg

        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        pass


def display_available() -> bool:
    """True if a window can be opened: a display (X11/Wayland, or macOS/Windows) is there."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _interactive_pyplot():
    """pyplot on an interactive backend, or None if no display or no such backend loads."""
    if not display_available():
        return None
    import matplotlib
    from matplotlib import rcsetup

    try:
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    interactive = {b.lower() for b in rcsetup.interactive_bk}
    if matplotlib.get_backend().lower() in interactive:
        return plt
    for backend in ("QtAgg", "TkAgg", "GTK4Agg", "GTK3Agg", "MacOSX", "WXAgg"):
        try:
            plt.switch_backend(backend)
            return plt
        except (ImportError, RuntimeError, ValueError):
            continue
    return None


class _Scene:
    """The artists of one frame: track, cart, two poles and a caption, updated in place."""

    def __init__(self, fig, constants: PoleConstants, title: str):
        from matplotlib.patches import Rectangle

        edge = constants.track_edge
        top = 2 * max(constants.pole1_half_length, constants.pole2_half_length)
        ax = fig.add_subplot(1, 1, 1)
        ax.set_xlim(-edge - 0.4, edge + 0.4)
        ax.set_ylim(-CART_HEIGHT - 0.25, top + 0.5)  # the captions sit above the highest tip
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_yticks([])
        ax.set_title(title, fontsize=9)
        rail = -CART_HEIGHT - 0.04
        ax.plot([-edge - 0.3, edge + 0.3], [rail, rail], color="0.4", lw=2)
        for side in (-edge, edge):
            ax.plot([side, side], [rail - 0.08, 0.35], color="tab:red", lw=1.5, ls="--")
            ax.text(side, 0.42, f"{side:+g} m", color="tab:red", ha="center", fontsize=8)
        self.cart = Rectangle((-CART_WIDTH / 2, -CART_HEIGHT), CART_WIDTH, CART_HEIGHT,
                              facecolor="tab:gray", edgecolor="black", zorder=3)
        ax.add_patch(self.cart)
        # Both poles hinge at the same point: the long one is drawn wide, the short one thin on top.
        (self.pole1,) = ax.plot([], [], color="tab:blue", lw=6, solid_capstyle="butt", zorder=4)
        (self.pole2,) = ax.plot([], [], color="tab:orange", lw=2.5, solid_capstyle="butt", zorder=5)
        (self.hinge,) = ax.plot([], [], "o", color="black", ms=4, zorder=6)
        ax.text(0.99, 0.97, f"long pole {2 * constants.pole1_half_length:g} m", color="tab:blue",
                transform=ax.transAxes, va="top", ha="right", fontsize=9)
        ax.text(0.99, 0.86, f"short pole {2 * constants.pole2_half_length:g} m", color="tab:orange",
                transform=ax.transAxes, va="top", ha="right", fontsize=9)
        self.text = ax.text(0.01, 0.97, "", transform=ax.transAxes, va="top", ha="left", fontsize=9,
                            family="monospace")
        self.constants = constants
        self.artists = (self.cart, self.pole1, self.pole2, self.hinge, self.text)

    def update(self, state, caption: str, colour: str = "black"):
        x = float(state[0])
        (x1, y1), (x2, y2) = pole_tips(state, self.constants)
        self.cart.set_x(x - CART_WIDTH / 2)
        self.pole1.set_data([x, x1], [0.0, y1])
        self.pole2.set_data([x, x2], [0.0, y2])
        self.hinge.set_data([x], [0.0])
        self.text.set_text(caption)
        self.text.set_color(colour)
        return self.artists


def _frames(records, every: int, max_frames: int | None, episodes: int, max_steps: int):
    """(episode, state, caption, colour) for every frame drawn, capped at ``max_frames``."""
    frames = []
    for e, (states, returns, failed) in enumerate(records):
        steps = len(states) - 1
        for t in frame_indices(steps, every):
            end = ""
            if t == steps:
                end = "  failed" if failed else ("  done" if steps >= max_steps else "")
            s = states[t]
            caption = (f"episode {e + 1}/{episodes}  step {t:4d}  return {returns[t]:6.0f}{end}\n"
                       f"x {s[0]:+.2f} m  theta1 {s[2]:+.3f}  theta2 {s[4]:+.3f} rad")
            frames.append((e, s, caption, "tab:red" if end == "  failed" else "black"))
            if max_frames is not None and len(frames) >= max_frames:
                return frames
    return frames


def render_episodes(config_path, genotype_path, episodes: int = 1, out_file=None, seed: int = 1,
                    fps: float = 25, max_frames: int | None = None, every: int | None = None,
                    dpi: int = 80, out=print) -> dict:
    """Animate ``episodes`` episodes of a genotype on the config's double pole.

    ``out_file`` ``.gif`` (Pillow) or ``.mp4`` (ffmpeg) is written atomically; without it a window
    opens if a display is available. ``every`` steps per frame (default: real time at ``fps``,
    so 2 at 25 fps); ``max_frames`` caps the frames over all episodes. The initial states are
    those of ``evoseed test --seed seed``. Returns {"frames", "episodes", "returns", "steps",
    "every", "fps", "out_file"}: returns and steps are per episode, over whole episodes.
    """
    check_test_episodes(episodes, seed, RenderError)
    if not fps > 0:
        raise RenderError(f"--fps {fps}: expected a positive number of frames per second")
    if max_frames is not None and max_frames < 1:
        raise RenderError(f"--max-frames {max_frames}: expected at least 1 frame")
    if every is None:
        every = max(1, round(1.0 / (fps * STEP_SECONDS)))
    if every < 1:
        raise RenderError(f"--every {every}: expected at least 1 step per frame")
    plt = None
    if out_file is not None:
        out_file = Path(out_file)
        kind = _check_suffix(out_file)
        if not out_file.parent.is_dir():
            raise RenderError(f"{out_file}: the folder {out_file.parent} does not exist")
    else:
        plt = _interactive_pyplot()
        if plt is None:
            raise RenderError("no display (or no interactive matplotlib backend) to show the animation in: "
                              "give --out FILE.gif (or FILE.mp4)")

    config = load_config(config_path)
    task = Task(config)
    if not hasattr(task, "variant"):
        raise RenderError(f"{config_path}: {config.key('environment')} = {task.name!r}: render draws the double-pole "
                          f"tasks only (for Gymnasium tasks use the environment's own render_mode)")
    genotype = task.use_genotype(load_genotype(genotype_path, task.genotype_size, task.genotype_needs()))
    constants = task.variant.constants
    env = DoublePole(constants, task.variant.velocities, task.max_steps)
    network = task.network
    network.set_params(genotype)
    states_e6 = episode_states(seed, keys.TEST, episodes=episodes)
    records = [record_episode(env, network, s, task.max_steps) for s in states_e6]
    returns = [float(r[-1]) for _, r, _ in records]
    steps = [len(st) - 1 for st, _, _ in records]
    frames = _frames(records, every, max_frames, episodes, task.max_steps)
    title = f"{Path(genotype_path).name} on {task.name} ({Path(config_path).name}), test seed {seed}"
    result = {"frames": len(frames), "episodes": episodes, "returns": returns, "steps": steps,
              "every": every, "fps": fps, "out_file": str(out_file) if out_file is not None else None}

    if out_file is None:
        from matplotlib import animation

        fig = plt.figure(figsize=(8, 3.4))
        scene = _Scene(fig, constants, title)
        fig.tight_layout()
        anim = animation.FuncAnimation(fig, lambda i: scene.update(frames[i][1], frames[i][2], frames[i][3]),
                                       frames=len(frames), interval=1000.0 / fps, repeat=False)
        plt.show()
        del anim
    else:
        _write(out_file, kind, frames, constants, title, fps, dpi)
    for e, (r, n) in enumerate(zip(returns, steps)):
        out(f"episode {e + 1}: return {r:.0f} in {n} steps")
    if out_file is not None:
        out(f"wrote {out_file} ({len(frames)} frames, a frame every {every} steps at {fps:g} fps)")
    return result


def _gif_frames(scene: _Scene, fig, frames):
    """Palette images of ``frames``: the static background drawn once, the moving artists blitted."""
    from PIL import Image

    canvas = fig.canvas
    scene.update(frames[0][1], frames[0][2], frames[0][3])
    canvas.draw()
    first = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    for artist in scene.artists:
        artist.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for artist in scene.artists:
        artist.set_visible(True)
    # One palette for the whole animation (frames share their colours): fast, and no flicker.
    palette = first.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [palette]
    for _, state, caption, colour in frames[1:]:
        canvas.restore_region(background)
        for artist in scene.update(state, caption, colour):
            fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    return images


def _write(out_file: Path, kind: str, frames, constants, title: str, fps: float, dpi: int) -> None:
    """Draw ``frames`` on an Agg canvas into ``out_file`` through a temporary file and a rename.

    GIF: Pillow, frames blitted over a background drawn once. MP4: matplotlib's FFMpegWriter.
    """
    from matplotlib import animation
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 3.4), dpi=dpi)
    FigureCanvasAgg(fig)
    scene = _Scene(fig, constants, title)
    fig.tight_layout()
    try:
        with atomic_output(out_file) as tmp:
            if kind == "gif":
                images = _gif_frames(scene, fig, frames)
                images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                               duration=round(1000.0 / fps), loop=0)
            else:
                writer = animation.FFMpegWriter(fps=fps)
                with writer.saving(fig, tmp, dpi):
                    for _, state, caption, colour in frames:
                        scene.update(state, caption, colour)
                        writer.grab_frame()
    except OutputError as err:
        raise RenderError(str(err)) from None
