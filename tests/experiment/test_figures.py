"""The report's figures are print-ready: drawn from a stored report's runs (docs/reproduce-
inchworm: ten seeds, 0 to 8 patterns each; the patterns figure of the extremes), no two texts
of a figure overlap (tick labels, titles, axis labels, legends, colour bars) and none leaves
the page; every numeric axis says its unit; every colour that encodes a value has a colour bar;
each figure is a 200 dpi PNG and a vector PDF."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import combinations
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.axis import Axis
from matplotlib.image import AxesImage
from matplotlib.text import Text
from matplotlib.transforms import Bbox
from PIL import Image

from experiment import figures
from tests.experiment.stored_analyses import REPO, stored_analyses, stored_controls

REPORT = REPO / "docs" / "reproduce-inchworm"
TOUCH_PX = 0.5
"""Boxes that share less than this (pixels) do not overlap (text boxes of a row may touch)."""

pytestmark = pytest.mark.skipif(not REPORT.is_dir(), reason=f"{REPORT} is absent")


def all_figures() -> Iterator[tuple[str, plt.Figure]]:
    analyses = stored_analyses(REPORT)
    yield "tipi", figures.tipi_figure(analyses)
    yield "tipi_controls", figures.tipi_controls_figure(analyses, stored_controls(REPORT))
    yield "mi_vs_distance", figures.mi_vs_distance_figure(analyses)
    yield "pattern_counts", figures.pattern_counts_figure(analyses)
    # the patterns figure of the run with the most patterns (two rows of cycles), of one with
    # none, and of one with a single row
    by_count = sorted(analyses, key=lambda analysis: len(analysis.patterns))
    for analysis in (by_count[-1], by_count[0], by_count[len(by_count) // 2]):
        yield f"patterns_seed{analysis.run.params['seed']}", figures.patterns_figure(analysis)


def shown_tick_labels(axis: Axis) -> list[Text]:
    """The tick labels drawn: visible, not empty, at a tick inside the axis' view."""
    low, high = sorted(axis.get_view_interval())
    margin = 1e-9 * max(1.0, high - low)
    return [
        label
        for tick in axis.get_major_ticks()
        if low - margin <= tick.get_loc() <= high + margin
        for label in (tick.label1, tick.label2)
        if label.get_visible() and label.get_text().strip()
    ]


def drawn_texts(figure: plt.Figure) -> list[Text]:
    """Every text the figure draws: titles, axis labels, tick labels, legends, free texts."""
    texts: list[Text] = [c for c in figure.get_children() if isinstance(c, Text)]
    for legend in figure.legends:
        texts += [*legend.get_texts(), legend.get_title()]
    for axes in figure.axes:
        if not axes.get_visible() or (not axes.axison and not axes.texts):
            continue
        texts += [c for c in axes.get_children() if isinstance(c, Text)]  # titles, axes.texts
        if axes.axison:
            for axis in (axes.xaxis, axes.yaxis):
                texts += [axis.label, axis.offsetText, *shown_tick_labels(axis)]
        legend = axes.get_legend()
        if legend is not None:
            texts += [*legend.get_texts(), legend.get_title()]
    return [t for t in texts if t.get_visible() and t.get_text().strip()]


def overlap(a: Bbox, b: Bbox) -> bool:
    return (
        min(a.x1, b.x1) - max(a.x0, b.x0) > TOUCH_PX
        and min(a.y1, b.y1) - max(a.y0, b.y0) > TOUCH_PX
    )


@pytest.fixture(scope="module")
def drawn() -> list[tuple[str, plt.Figure]]:
    drawn = list(all_figures())
    for _, figure in drawn:
        figure.canvas.draw()  # lays out (constrained layout) as saving does
    yield drawn
    for _, figure in drawn:
        plt.close(figure)


def test_no_two_texts_of_a_figure_overlap_and_none_leaves_the_page(
    drawn: list[tuple[str, plt.Figure]],
) -> None:
    for name, figure in drawn:
        renderer = figure.canvas.get_renderer()
        boxes = [
            (text.get_text(), text.get_window_extent(renderer)) for text in drawn_texts(figure)
        ]
        assert len(boxes) > 5, name
        clashes = [
            (a, b) for (a, box_a), (b, box_b) in combinations(boxes, 2) if overlap(box_a, box_b)
        ]
        assert not clashes, f"{name}: overlapping texts {clashes}"
        page = figure.bbox
        outside = [
            text
            for text, box in boxes
            if box.x0 < page.x0 - 1
            or box.y0 < page.y0 - 1
            or box.x1 > page.x1 + 1
            or box.y1 > page.y1 + 1
        ]
        assert not outside, f"{name}: texts beyond the page {outside}"


def _numeric(labels: list[Text]) -> bool:
    return all(
        label.get_text().replace("−", "-").replace(".", "").lstrip("-+").isdigit()
        for label in labels
    )


def test_every_numeric_axis_names_its_unit(drawn: list[tuple[str, plt.Figure]]) -> None:
    for name, figure in drawn:
        for axes in figure.axes:
            if not axes.axison:
                continue
            for axis in (axes.xaxis, axes.yaxis):
                labels = shown_tick_labels(axis)
                if labels and _numeric(labels):
                    label = axis.label.get_text()
                    ticks = [t.get_text() for t in labels]
                    assert "(" in label and ")" in label, f"{name}: no unit on {label!r} {ticks}"


def test_every_colour_scale_has_a_colour_bar(drawn: list[tuple[str, plt.Figure]]) -> None:
    for name, figure in drawn:
        images = [image for axes in figure.axes for image in axes.get_images()]
        with_bar = [image for image in images if image.colorbar is not None]
        for image in images:
            assert isinstance(image, AxesImage)
            assert any(bar.norm is image.norm for bar in with_bar), (
                f"{name}: an image without colour bar"
            )
            if image.colorbar is not None:
                assert image.colorbar.ax.get_ylabel(), f"{name}: a colour bar without a label"


def test_each_figure_is_a_200_dpi_png_and_a_vector_pdf(tmp_path: Path) -> None:
    analyses = stored_analyses(REPORT)[:2]
    written = [
        figures.plot_tipi(analyses, tmp_path / "tipi.png"),
        figures.plot_patterns(analyses[0], tmp_path / "patterns_seed1.png"),
    ]
    for png in written:
        with Image.open(png) as image:
            dpi = image.info["dpi"]
            width_in, height_in = image.size[0] / dpi[0], image.size[1] / dpi[1]
        assert min(dpi) >= 199.5
        assert 3.0 <= width_in <= 8.0 and 2.0 <= height_in <= 10.0  # a printable size
        pdf = figures.vector_path(png).read_bytes()
        assert pdf.startswith(b"%PDF") and b"/Font" in pdf  # its text is text, not pixels
