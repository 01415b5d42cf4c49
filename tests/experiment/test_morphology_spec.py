"""`examples/morphology.toml` is a valid sweep: its cells are the inchworm's lengths × cell
counts × seeds, each robot the generator's body (voxel and cell counts by the spec sheet's
closed form), all from the neutral start."""

from __future__ import annotations

from pathlib import Path

from experiment.sweep_spec import expand, read_spec
from sim.voxcad import load_robot_file

SPEC = Path(__file__).resolve().parents[2] / "examples" / "morphology.toml"


def test_the_morphology_sweep_crosses_length_cells_and_seeds(tmp_path) -> None:
    cells = expand(read_spec(SPEC), robots_dir=tmp_path)
    lengths, cell_counts, seeds = (8, 12, 16, 24), (2, 3, 4), (1, 2, 3, 4, 5)
    assert len(cells) == len(lengths) * len(cell_counts) * len(seeds)
    seen = set()
    for cell in cells:
        robot = load_robot_file(cell.settings.robot)
        length, width, height = robot.material_grid.shape
        assert (width, height) == (3, 2)
        assert robot.voxel_count == length * 3 * 2
        seen.add((length, robot.cell_count, cell.settings.seed))
        assert cell.settings.start == "neutral" and cell.settings.steps == 200
    expected = {(n, c, s) for n in lengths for c in cell_counts for s in seeds}
    assert seen == expected
