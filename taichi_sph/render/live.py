"""`view`: a live window on a desktop. The simulation runs and is drawn as it goes.

Keys: space pauses and resumes, s advances one step (paused), r resets to the initial state,
c cycles the look (2D: pressure contours, particles by pressure, particles by speed; 3D:
particles by pressure, by speed, the pressure slice), escape quits. The simulated time,
the step rate and the colour range are written with window.GUI, which works in a real
window. `max_frames` and `screenshot` make it testable under Xvfb.
"""

from __future__ import annotations

import time as clock
from dataclasses import dataclass, replace

import taichi as ti

from taichi_sph.render.frames import Renderer
from taichi_sph.render.options import FrameOptions
from taichi_sph.render.window import open_window

LOOKS_2D = (("contour", "pressure"), ("particles", "pressure"), ("particles", "speed"))
LOOKS_3D = (("particles", "pressure"), ("particles", "speed"), ("contour", "pressure"))
FRAME_BUDGET_S = 1 / 30  # stepping time per drawn frame; at least one step is always taken
PANEL_PX = (470, 110)  # the text panel's size: four lines of GGUI's default font
HELP = "space pause   s step   r reset   c colours   esc quit"


@dataclass(frozen=True)
class ViewState:
    paused: bool = False
    step_once: bool = False
    reset: bool = False
    quit: bool = False
    look: int = 0


def apply_key(state: ViewState, key: str, n_looks: int) -> ViewState:
    """The state after a key press (GGUI key names: ' ', 's', 'r', 'c', 'Escape')."""
    if key == ti.ui.SPACE:
        return replace(state, paused=not state.paused)
    if key == "s":
        return replace(state, paused=True, step_once=True)
    if key == "r":
        return replace(state, reset=True)
    if key == "c":
        return replace(state, look=(state.look + 1) % n_looks)
    if key == ti.ui.ESCAPE:
        return replace(state, quit=True)
    return state


class StepRate:
    """Steps per second of stepping wall time, over the last second or so; the first batch,
    which compiles the step kernel, is left out."""

    def __init__(self):
        self.steps, self.seconds, self.rate = 0, 0.0, 0.0
        self.compiled = False

    def add(self, steps: int, seconds: float) -> None:
        if not self.compiled:
            self.compiled = True
            return
        self.steps += steps
        self.seconds += seconds
        if self.seconds >= 1.0:
            self.rate, self.steps, self.seconds = self.steps / self.seconds, 0, 0.0

    def text(self) -> str:
        return f"{self.rate:.1f} steps/s" if self.rate else "measuring steps/s"


def advance(sim, budget_s: float, single: bool) -> int:
    """Step until the wall-clock budget is spent (at least once), or once when `single`."""
    start = clock.perf_counter()
    steps = 0
    while True:
        if sim.probe_rows == sim.probes.chunk:
            sim.take_probe_rows()  # the view records nothing; keep the probe buffer from filling
        sim.step()
        steps += 1
        if single or sim.time >= sim.scene.time.end or clock.perf_counter() - start >= budget_s:
            return steps


def view(scene, size: tuple[int, int] = (1280, 720), options: FrameOptions | None = None,
         max_frames: int | None = None, screenshot: str | None = None) -> dict:
    """Run `scene` in a live window until the user quits (or `max_frames` frames are drawn).

    Call backend.init() first. Returns {"frames", "steps", "time"}."""
    from taichi_sph.sph import levels
    from taichi_sph.sph.solver import BlowUp

    sim = levels.simulation(scene)
    window = open_window(f"taichi-sph view: {scene.info.name}", size, show=True)
    # with resolution.levels the window draws the finest level: the plate, its box and band
    renderer = Renderer(levels.finest(sim), replace(options or FrameOptions(), size=tuple(size)), window=window)
    looks = LOOKS_3D if scene.dim == 3 else LOOKS_2D
    gui = window.get_gui()
    opts = renderer.options
    state = ViewState(look=looks.index((opts.mode, opts.colour_by if opts.mode == "particles" else "pressure")))
    pressure_scale = renderer.pressure_scale(movie=True)  # a live window is a movie: no flicker
    rate, message, frames = StepRate(), "", 0
    panel = (min(0.98, PANEL_PX[0] / size[0]), min(0.98, PANEL_PX[1] / size[1]))  # width, height fractions
    try:
        while window.running:
            for event in window.get_events(ti.ui.PRESS):
                state = apply_key(state, event.key, len(looks))
            if state.reset:
                sim.reset()
                state, message = replace(state, reset=False), ""
            stepping = not state.quit and (not state.paused or state.step_once)
            if stepping and sim.time < scene.time.end and not message:
                try:
                    start = clock.perf_counter()
                    steps = advance(sim, FRAME_BUDGET_S, single=state.step_once)
                    rate.add(steps, clock.perf_counter() - start)
                except BlowUp as exc:
                    message = f"{exc} (r resets)"
                state = replace(state, step_once=False)
            if sim.time >= scene.time.end and not message:
                message = f"end of the run, t = {scene.time.end:g} s (r restarts)"
            mode, colour_by = looks[state.look]
            low, high = renderer.draw(mode, colour_by, scale=pressure_scale)
            quantity = renderer.colour_quantity(mode, colour_by)
            unit, scale = ("bar", 1e-5) if quantity == "pressure" else ("m/s", 1.0)
            with gui.sub_window("taichi-sph", 0.01, 0.01, *panel) as panel_window:
                panel_window.text(f"t = {sim.time:.5f} s   step {sim.step_count}   {rate.text()}"
                           + ("   paused" if state.paused else ""))
                panel_window.text(f"{mode}, {quantity} {low * scale:.3g} .. {high * scale:.3g} {unit}")
                panel_window.text(HELP)
                if message:
                    panel_window.text(message)
            frames += 1
            last = state.quit or (max_frames is not None and frames >= max_frames)
            if last and screenshot:  # the frame on screen when the view ends
                window.save_image(str(screenshot))
            window.show()
            if last:
                break
    finally:
        window.destroy()
    return dict(frames=frames, steps=sim.step_count, time=sim.time)
