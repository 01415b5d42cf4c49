"""The viewer's live plots of one session: TiPI, accelerometer, strains and motors over steps.

A rolling window of `PLOT_STEPS` control steps; the dashboard feeds each frame of the session on
view and draws after each.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import viser
import viser.uplot

from server.records import SessionRecord

PLOT_STEPS = 300
"""Control steps shown in the live plots (a rolling window)."""
SERIES_COLOURS = ("#d9480f", "#1971c2", "#2f9e44", "#ae3ec9", "#f59f00", "#0c8599", "#e64980")


class PlotSet:
    """The live plots of one session: TiPI, accelerometer, strains and motors over steps."""

    def __init__(self, gui: viser.GuiApi, record: SessionRecord) -> None:
        units = [row[1] for row in record.sensor_channels]
        names = [row[0] for row in record.sensor_channels]
        self._acceleration = [i for i, unit in enumerate(units) if unit == "g"]
        self._strain = [i for i, unit in enumerate(units) if unit != "g"]
        motor_names = [row[0] for row in record.motor_channels]
        self._steps: deque[float] = deque(maxlen=PLOT_STEPS)
        self._tipi: deque[float] = deque(maxlen=PLOT_STEPS)
        self._sensors: deque[np.ndarray] = deque(maxlen=PLOT_STEPS)
        self._motors: deque[np.ndarray] = deque(maxlen=PLOT_STEPS)
        self._n_sensors = len(names)
        self._n_motors = len(motor_names)
        self.tipi = _plot(gui, "TiPI (nats)", ["TiPI"])
        self.acceleration = _plot(gui, "accelerometer (g)", [names[i] for i in self._acceleration])
        self.strain = _plot(gui, "cell strain", [names[i] for i in self._strain])
        self.motors = _plot(gui, "motors", motor_names)

    def add(
        self, step: int, stats: dict[str, float], sensors: np.ndarray, motors: np.ndarray
    ) -> None:
        """Append one step (an older step than the last starts the window over)."""
        if self._steps and step <= self._steps[-1]:
            for history in (self._steps, self._tipi, self._sensors, self._motors):
                history.clear()
        self._steps.append(float(step))
        tipi = stats.get("tipi", math.nan)
        self._tipi.append(float(tipi) if tipi is not None else math.nan)
        self._sensors.append(_fit(sensors, self._n_sensors))
        self._motors.append(_fit(motors, self._n_motors))

    def draw(self) -> None:
        """Send the windows to the browsers."""
        if not self._steps:
            return
        steps = np.array(self._steps)
        sensors = np.array(self._sensors)
        motors = np.array(self._motors)
        tipi = np.array(self._tipi)
        # uPlot ranges its axis over the values, and a NaN (no estimate yet: the first 4n steps)
        # makes that range NaN and the whole curve vanish, so only estimated steps are sent.
        estimated = np.isfinite(tipi)
        if estimated.any():
            self.tipi.data = (steps[estimated], tipi[estimated])
        self.acceleration.data = (steps, *(sensors[:, i] for i in self._acceleration))
        self.strain.data = (steps, *(sensors[:, i] for i in self._strain))
        self.motors.data = (steps, *motors.T)

    def remove(self) -> None:
        """Take the plots out of the GUI."""
        for plot in (self.tipi, self.acceleration, self.strain, self.motors):
            plot.remove()


def _fit(values: np.ndarray, size: int) -> np.ndarray:
    out = np.full(size, np.nan)
    values = np.asarray(values, dtype=np.float64)[:size]
    out[: values.size] = values
    return out


def _plot(gui: viser.GuiApi, title: str, labels: list[str]) -> viser.GuiUplotHandle:
    series = [viser.uplot.Series(label="step")]
    series += [
        viser.uplot.Series(label=label, stroke=SERIES_COLOURS[i % len(SERIES_COLOURS)], width=2)
        for i, label in enumerate(labels)
    ]
    empty = np.zeros(1)
    return gui.add_uplot(
        data=tuple(empty for _ in series),
        series=tuple(series),
        title=title,
        scales={"x": viser.uplot.Scale(time=False, auto=True), "y": viser.uplot.Scale(auto=True)},
        aspect=2.0,
    )
