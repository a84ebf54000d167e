"""Frames of the two environments, drawn with matplotlib (imported lazily, Agg for ``rgb_array``).

The manipulator is drawn to scale in its base frame: link 3 from joint 3, at ``CoP − L_CoP (cos θ,
sin θ)`` with the nominal ``L_CoP``, to beyond the CoP; joint 3, the CoP, the target pose as a
faded ghost, the path traced by the CoP, and the time and plan step. The chained form is drawn in
the ``(ξ1, ξ3)`` plane with ``ξ2 = tan θ`` as the heading of an arrow, likewise with target, path,
time and step.

The static part of a frame (axes, target) is drawn once per episode and restored from a copy;
only the moving artists are drawn per frame (a few milliseconds at 480 × 480).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from chainedform.envs.task import N_STEPS, plan_step

if TYPE_CHECKING:  # matplotlib is imported when a renderer is made
    from matplotlib.artist import Artist

__all__ = ["FRAME_SIZE", "Renderer"]

FRAME_SIZE = (480, 480)
"""Frame width and height [px] (multiples of 16, as video encoders want)."""

_DPI = 80
_LINK_BEYOND = 0.25  # how far link 3 extends past the CoP, as a fraction of L_CoP


class Renderer:
    """The figure of one env; redraws the static part when an episode starts.

    Args:
        env: a :class:`~chainedform.envs.rest_to_rest.RestToRestEnv` (after ``reset``); the renderer
            reads its public members (``path``, ``target``, ``nominal_start``, ``sample_index``,
            ``env_params``, ``episode_id``, ``system``, ``params``).
        human: show the figure in a window (pyplot, interactive backend) instead of rendering
            off screen. Without a display (a non-interactive backend) a warning says so once and the
            frames are drawn off screen, shown nowhere: ``render()`` still returns None, as Gymnasium's
            human mode does (so that ``check_env`` passes on a headless machine).
    """

    def __init__(self, env: Any, human: bool = False) -> None:
        self.human = human
        self.window = False  # a human mode's window (none without a display)
        self.manipulator = env.system.view.style == "link"
        w, h = FRAME_SIZE
        if human:
            import matplotlib

            backend = matplotlib.get_backend().lower()
            if backend in ("agg", "pdf", "ps", "svg", "cairo", "template") or "inline" in backend:
                import gymnasium as gym

                gym.logger.warn(
                    f"render_mode='human' needs a display, but matplotlib's backend is {backend!r} (no display "
                    "found): no window is shown; use render_mode='rgb_array' to get frames, or set MPLBACKEND to "
                    "an interactive one"
                )
                self.window = False
            else:
                self.window = True
        if human and self.window:
            import matplotlib.pyplot as plt

            plt.ion()
            self.fig = plt.figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
            FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes((0.13, 0.09, 0.84, 0.84))
        ax = self.ax
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        if self.manipulator:
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            self.L = float(env.params.L_cop)
        else:
            ax.set_xlabel("ξ1")
            ax.set_ylabel("ξ3")
            self.L = 0.4  # the heading arrow's length, in ξ units
        from matplotlib.patches import FancyArrow

        ghost: dict[str, Any] = dict(color="tab:green", alpha=0.35, animated=False)
        (self.target_link,) = ax.plot([], [], lw=6, solid_capstyle="round", **ghost)
        (self.target_mark,) = ax.plot([], [], "x", ms=10, mew=2, **ghost)
        (self.path,) = ax.plot([], [], lw=1.2, color="tab:blue", alpha=0.7, animated=True)
        (self.link,) = ax.plot([], [], lw=6, color="tab:gray", solid_capstyle="round", animated=True)
        arrow: dict[str, Any] = dict(
            width=0.04 * self.L, head_width=0.25 * self.L, head_length=0.3 * self.L, length_includes_head=True
        )
        self.target_arrow = FancyArrow(0, 0, 0, 0, color="tab:green", alpha=0.35, **arrow)
        self.arrow = FancyArrow(0, 0, 0, 0, color="tab:gray", animated=True, **arrow)
        ax.add_patch(self.target_arrow)
        ax.add_patch(self.arrow)
        self.target_arrow.set_visible(not self.manipulator)
        self.arrow.set_visible(not self.manipulator)
        (self.joint,) = ax.plot([], [], "o", ms=9, mfc="white", mec="k", mew=1.5, animated=True)
        (self.cop,) = ax.plot([], [], "x", ms=10, mew=2.5, color="tab:red", animated=True)
        self.text = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", family="monospace", animated=True)
        self.title = ax.set_title("")
        self.episode = -1
        self.background: Any = None
        self.box: tuple[float, float, float, float] | None = None

    def _pose(self, p: Any) -> tuple[list[float], list[float], tuple[float, float] | None]:
        """Link 3 (xs, ys) and joint 3 of a pose ``(x, y, θ)``, or the heading arrow of ``(ξ1, ξ2, ξ3)``.

        The arrow goes from ``(ξ1, ξ3)`` to ``(ξ1, ξ3) + L (cos θ, sin θ)`` with ``θ = arctan ξ2``;
        there is no joint then.
        """
        if self.manipulator:
            x, y, th = float(p[0]), float(p[1]), float(p[2])
            c, s = math.cos(th), math.sin(th)
            j = (x - self.L * c, y - self.L * s)
            end = (x + _LINK_BEYOND * self.L * c, y + _LINK_BEYOND * self.L * s)
            return [j[0], end[0]], [j[1], end[1]], j
        x, y, th = float(p[0]), float(p[2]), math.atan(float(p[1]))
        return [x, x + self.L * math.cos(th)], [y, y + self.L * math.sin(th)], None

    def _static(self, env: Any, path: NDArray[np.float64]) -> None:
        """Limits, title and target of an episode; keeps a copy of the drawn background."""
        pts = np.vstack([path[:, :3], np.asarray(env.target)[None], np.asarray(env.nominal_start)[None]])
        xy = pts[:, [0, 1]] if self.manipulator else pts[:, [0, 2]]
        center = (xy.min(axis=0) + xy.max(axis=0)) / 2
        half = float((xy.max(axis=0) - xy.min(axis=0)).max()) / 2 + 1.3 * self.L  # square, equal scales
        lo, hi = center - half, center + half
        self.box = (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))
        self.ax.set_xlim(lo[0], hi[0])
        self.ax.set_ylim(lo[1], hi[1])
        xs, ys, _ = self._pose(env.target)
        if self.manipulator:
            self.target_link.set_data(xs, ys)
        else:
            self.target_arrow.set_data(x=xs[0], y=ys[0], dx=xs[1] - xs[0], dy=ys[1] - ys[0])
        g = env.target
        self.target_mark.set_data([g[0]], [g[1] if self.manipulator else g[2]])
        name = (
            "Manipulator-v0: link 3, joint 3 o, CoP ×"
            if self.manipulator
            else ("ChainedForm-v0: (ξ1, ξ3), heading arctan ξ2")
        )
        self.title.set_text(name)
        canvas: Any = self.fig.canvas  # the backend's (Agg, or an interactive one): both blit
        canvas.draw()
        self.background = canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, env: Any) -> NDArray[np.uint8] | None:
        """The frame of ``env`` now."""
        path = np.asarray(env.path, dtype=float)
        px, py = (path[:, 0], path[:, 1]) if self.manipulator else (path[:, 0], path[:, 2])
        box = self.box
        outside = box is None or not (box[0] <= px[-1] <= box[1] and box[2] <= py[-1] <= box[3])
        if env.episode_id != self.episode or outside:
            self.episode = env.episode_id
            self._static(env, path)
        canvas: Any = self.fig.canvas  # the backend's (Agg, or an interactive one): both blit
        canvas.restore_region(self.background)
        self.path.set_data(px, py)
        xs, ys, j = self._pose(path[-1])
        if self.manipulator:
            self.link.set_data(xs, ys)
            self.joint.set_data([j[0]], [j[1]])  # type: ignore[index]
            moving: tuple[Artist, ...] = (self.path, self.link, self.joint, self.cop, self.text)
        else:
            self.arrow.set_data(x=xs[0], y=ys[0], dx=xs[1] - xs[0], dy=ys[1] - ys[0])
            moving = (self.path, self.arrow, self.cop, self.text)
        self.cop.set_data([px[-1]], [py[-1]])
        k = env.sample_index
        p = env.env_params
        step = f"step {plan_step(k, p.samples_per_period)}/{N_STEPS}" if k < p.n_samples else "plan over"
        self.text.set_text(f"t = {k * env.cfg.dt:5.2f} s   {step}")
        for artist in moving:
            self.ax.draw_artist(artist)
        if self.human:
            if self.window:
                canvas.blit(self.fig.bbox)
                canvas.flush_events()
            return None
        buf = np.asarray(canvas.buffer_rgba())
        return np.ascontiguousarray(buf[:, :, :3])

    def close(self) -> None:
        """Close the window (``human``) and release the figure."""
        if self.human and self.window:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None  # type: ignore[assignment]
