"""Headless MP4 videos: the robot replaying its best path in MuJoCo, with the final tree drawn in.

The path is replayed through the robot's own local controller: from the start, one
extension toward each next node of the path, each starting where the last one ended, and
stopped where it enters a region, exactly as ``Robot.extend`` does. The frames show the
MuJoCo model (the robot, its goal, puddles or obstacles) from the robot's camera, with the
tree's edges drawn into the scene as thin lines coloured by V and the path in red.
Frames go to an H.264 MP4 through imageio's ffmpeg plugin (imageio-ffmpeg ships ffmpeg).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from rrtpi_mj.errors import ConfigurationError
from rrtpi_mj.viz.scene import Lines, SceneRenderer, frame_size, make_renderer

__all__ = ["Replay", "VideoStats", "make_renderer", "parse_size", "render_video", "replay_motions", "replay_path"]

#: seconds a kinematic (physics-free) extension takes in a video
KINEMATIC_EDGE_SECONDS = 0.1
#: the length a video aims at when no speed is given, seconds
TARGET_SECONDS = 15.0
PATH_RGBA = np.array([0.85, 0.12, 0.10, 1.0], dtype=np.float32)
#: the tree path drawn beside a replayed plan
TREE_PATH_RGBA = np.array([0.95, 0.60, 0.10, 1.0], dtype=np.float32)


class Replay(NamedTuple):
    """The best path executed from its start.

    Attributes:
        states: (T, d) planning states at every substep, wrapped coordinates unwrapped so
            the motion is continuous.
        times: (T,) simulated seconds of each state.
        terminal: the Terminal code the replay ended in (0 if it ended in none).
        nodes_reached: how many path nodes the replay extended toward.
        edge_ends: (nodes_reached,) index into ``states`` where each extension ended.
    """

    states: np.ndarray
    times: np.ndarray
    terminal: int
    nodes_reached: int
    edge_ends: np.ndarray


@dataclass(frozen=True)
class VideoStats:
    """What ``render_video`` wrote and how fast."""

    path: Path
    frames: int
    width: int
    height: int
    fps: int
    speed: float
    simulated_seconds: float
    render_seconds: float
    terminal: int

    @property
    def render_fps(self) -> float:
        """Frames rendered and encoded per wall-clock second."""
        return self.frames / self.render_seconds if self.render_seconds > 0 else float("inf")


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480), or a ConfigurationError saying what is expected."""
    try:
        w, h = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise ConfigurationError(f"size must look like 640x480, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096) or w % 2 or h % 2:
        raise ConfigurationError(f"size must be two even numbers from 16 to 4096 (H.264 needs even), got {text!r}")
    return w, h


def _substep_seconds(domain: Any) -> float | None:
    controller = domain.controller
    seconds = getattr(controller, "substep_seconds", None)
    return float(seconds) if seconds else None


def replay_path(domain: Any, path: np.ndarray, rng: np.random.Generator | None = None) -> Replay:
    """Execute a path of planning states (K, d) with the domain's local controller.

    Each extension starts where the previous one ended (at rest, as every extension does)
    and moves toward the next node; the replay stops where the motion first enters a
    terminal region, as the tree's own extension did.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) < 1 or path.shape[1] != domain.space.dim:
        raise ConfigurationError(f"path must be (K, {domain.space.dim}) states, got shape {path.shape}")
    rng = np.random.default_rng(0) if rng is None else rng
    dt = _substep_seconds(domain)
    space = domain.space
    states = [path[0]]
    times = [0.0]
    current = path[0]
    terminal = 0
    reached = 0
    ends = []
    for target in path[1:]:
        motion = domain.motion(current, target, rng)
        if len(motion) < 2:  # the simulation diverged: the tree never held this edge
            break
        step_dt = dt if dt is not None else KINEMATIC_EDGE_SECONDS / (len(motion) - 1)
        for k, state in enumerate(motion[1:], start=1):
            # Continue the previous state's unwrapped angle: the short way across the seam.
            states.append(states[-1] + space.difference(motion[k - 1], state))
            times.append(times[-1] + step_dt)
        reached += 1
        ends.append(len(states) - 1)
        terminal = int(domain.classify(motion[-1:])[0])
        if terminal:
            break
        current = space.normalize(motion[-1])
    return Replay(np.asarray(states), np.asarray(times), terminal, reached, np.asarray(ends, dtype=int))


def replay_motions(domain: Any, motions: Sequence[np.ndarray], substep_seconds: float | None = None) -> Replay:
    """The replay of motions already simulated, e.g. a plan's (``Plan.motions``): no new simulation.

    Args:
        domain: the robot the motions were simulated on.
        motions: one (M_i, d) array of substeps per leg, first its start; each leg starts
            where the previous one ended (wrapped coordinates may differ by a period).
        substep_seconds: simulated seconds per substep (None: KINEMATIC_EDGE_SECONDS each).
    """
    space = domain.space
    dt = KINEMATIC_EDGE_SECONDS if substep_seconds is None else float(substep_seconds)
    pieces = [np.asarray(m, dtype=float) for m in motions if len(m)]
    if not pieces:
        raise ConfigurationError("a replay needs at least one motion")
    states = [pieces[0][:1]]
    ends = []
    count = 1
    for motion in pieces:
        # Continue the previous leg's unwrapped coordinates: the short way across the seam.
        # (the motion's start, moved by whole periods to lie nearest the previous end)
        shift = states[-1][-1] + space.difference(states[-1][-1], motion[0]) - motion[0]
        states.append(motion[1:] + shift)
        count += len(motion) - 1
        ends.append(count - 1)
    path = np.concatenate(states)
    terminal = int(domain.classify(space.normalize(path[-1:]))[0])
    times = dt * np.arange(len(path))
    return Replay(path, times, terminal, len(pieces), np.asarray(ends, dtype=int))


def _edge_colours(values: np.ndarray) -> np.ndarray:
    from matplotlib import colormaps

    values = np.asarray(values, dtype=float)
    # Percentiles, not the extremes: a few goal-side nodes near +100 would leave the rest one colour.
    lo, hi = np.nanpercentile(values, [2, 98])
    scaled = np.clip((values - lo) / (hi - lo), 0, 1) if hi > lo else np.zeros_like(values)
    return colormaps["viridis"](scaled).astype(np.float32)


def render_video(
    domain: Any,
    path: np.ndarray,
    out_file: str | Path,
    *,
    tree_states: np.ndarray | None = None,
    tree_parents: np.ndarray | None = None,
    node_values: np.ndarray | None = None,
    fps: int = 30,
    size: tuple[int, int] = (640, 480),
    speed: float | None = None,
    progress: bool = True,
    rng: np.random.Generator | None = None,
    strip: str | Path | None = None,
    strip_frames: int = 4,
    motions: Sequence[np.ndarray] | None = None,
    substep_seconds: float | None = None,
) -> VideoStats:
    """Render the robot replaying ``path`` to an H.264 MP4.

    Args:
        domain: a Robot (it has ``model``, ``motion``, ``qpos``, ``scene_points``, ``camera``
            and ``scene_lift``).
        path: (K, d) planning states of the path, first the start.
        out_file: the MP4 to write (written to a temporary name, then renamed).
        tree_states, tree_parents: the tree to draw (optional), its edges coloured by
            ``node_values`` (V at each node).
        fps: frames per second of the video.
        size: (width, height) in pixels, both even.
        speed: simulated seconds per video second; default: real time, or faster so
            that the video lasts at most about 15 s.
        progress: show a tqdm bar (on a terminal only).
        rng: noise source of the replay (default seeded 0).
        strip: also write a PNG of ``strip_frames`` frames side by side (first to last).
        motions: replay these simulated motions instead (a plan's ``Plan.motions``, with
            its ``substep_seconds``); ``path`` (e.g. the tree path) is then drawn as a
            static line beside the replay's trace.

    Returns:
        VideoStats, with the render rate.

    Raises:
        RenderingError: no OpenGL backend works (the message says what to set or install).
        ConfigurationError: bad fps, size or speed.
    """
    import imageio.v2 as imageio
    from tqdm.auto import tqdm

    if not isinstance(fps, int | np.integer) or not 1 <= fps <= 240:
        raise ConfigurationError(f"fps must be an integer from 1 to 240, got {fps!r}")
    width, height = frame_size(size)
    out_file = Path(out_file)
    if out_file.suffix.lower() != ".mp4":
        raise ConfigurationError(f"the video file must end in .mp4, got {out_file}")

    replay = replay_path(domain, path, rng) if motions is None else replay_motions(domain, motions, substep_seconds)
    duration = float(replay.times[-1])
    if speed is None:
        speed = max(1.0, duration / TARGET_SECONDS)
    if not np.isfinite(speed) or speed <= 0:
        raise ConfigurationError(f"speed must be a positive number, got {speed!r}")
    frame_times = np.arange(0.0, duration + 1e-9, speed / fps)
    if len(frame_times) < 2 or frame_times[-1] < duration - 1e-9:
        frame_times = np.append(frame_times, duration)  # the last frame shows where the path ends
    frames = np.column_stack(
        [np.interp(frame_times, replay.times, replay.states[:, j]) for j in range(domain.space.dim)]
    )

    lift = np.array([0.0, 0.0, float(domain.scene_lift)])
    lines = []
    if tree_states is not None and tree_parents is not None and len(tree_states) > 1:
        tree_states = np.asarray(tree_states, dtype=float)
        child = np.arange(1, len(tree_states))
        points = domain.scene_points(tree_states)
        a, b = points[np.asarray(tree_parents)[child]], points[child]
        colours = (
            _edge_colours(np.asarray(node_values)[child])
            if node_values is not None
            else np.tile(np.array([0.3, 0.45, 0.7, 1.0], dtype=np.float32), (len(child), 1))
        )
        lines.append(Lines(a, b, colours, 1.5))
    if motions is not None and len(path) > 1:  # the tree path beside the replayed plan
        ref3 = domain.scene_points(np.asarray(path, dtype=float)) + 0.5 * lift
        lines.append(Lines(ref3[:-1], ref3[1:], np.tile(TREE_PATH_RGBA, (len(ref3) - 1, 1)), 2.5))
    # The path drawn so far: the fingertip's, the site's (or the mass's) trace through the frames.
    trace3 = domain.scene_points(frames) + lift
    trail = Lines(trace3[:-1], trace3[1:], np.tile(PATH_RGBA, (len(trace3) - 1, 1)), 4.0)
    trail_counts = np.arange(len(frames))
    keep = set(np.linspace(0, len(frames) - 1, max(1, strip_frames)).round().astype(int).tolist()) if strip else set()
    kept: list[np.ndarray] = []

    renderer = SceneRenderer(domain, (width, height), max_lines=sum(len(x) for x in lines) + len(trail))
    out_file.parent.mkdir(parents=True, exist_ok=True)
    partial = out_file.with_name(f".{out_file.stem}.partial.mp4")
    started = time.perf_counter()
    try:
        writer = imageio.get_writer(
            partial,
            fps=fps,
            codec="libx264",
            quality=7,
            pixelformat="yuv420p",
            macro_block_size=2,
            ffmpeg_log_level="error",
        )
        try:
            bar = tqdm(frames, unit="frame", disable=None if progress else True, desc="rendering")
            for index, (state, trail_count) in enumerate(zip(bar, trail_counts, strict=True)):
                overlays = [(group, None) for group in lines] + [(trail, int(trail_count))]
                pixels = renderer.frame(state, overlays)
                writer.append_data(pixels)
                if index in keep:
                    kept.append(pixels.copy())
        finally:
            writer.close()
        os.replace(partial, out_file)
        if strip is not None and kept:
            from PIL import Image

            Image.fromarray(np.concatenate(kept, axis=1)).save(strip, optimize=True)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    finally:
        renderer.close()
    seconds = time.perf_counter() - started
    return VideoStats(out_file, len(frames), width, height, fps, float(speed), duration, seconds, replay.terminal)
