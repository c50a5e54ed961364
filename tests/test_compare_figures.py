"""`gridhvac compare`'s figures show one cell (the first of each env id): every title says which."""

from __future__ import annotations

from gridhvac_env.baselines.compare import COMPARE_REWARD, run_comparison, scenario_env_ids
from gridhvac_env.baselines.figures import comparison_figures
from gridhvac_env.evaluation import paired_cells

NOSYNC, _ = scenario_env_ids("individual")


def _titles(fig) -> str:
    texts = [ax.get_title() for ax in fig.axes] + [fig.get_suptitle()]
    return "\n".join(t for t in texts if t)


def test_every_comparison_figure_names_its_cell_in_the_title():
    cells = paired_cells([NOSYNC], days=["07-19", "07-08"], home_seeds=[1, 0], reward=COMPARE_REWARD,
                         start_minute=720, episode_minutes=4)
    _, first = run_comparison(["deadband", "slotted"], cells, progress=False)
    figures = comparison_figures(first, base_agent="deadband")
    assert len(figures) == 7        # 3 bar charts, the net load, 1 envelope, 2 panels
    cell = f"{NOSYNC} · nosync, individual layout\nfirst cell: day 07-19 · home seed 1 · minutes 720-724"
    for name, fig in figures:
        title = _titles(fig)
        assert cell in title, f"{name}: the title {title!r} does not name the cell"
    panels = {name: _titles(fig) for name, fig in figures if "_panel_" in name}
    assert sorted(panels) == ["nosync-individual_s890_panel_deadband.png", "nosync-individual_s890_panel_slotted.png"]
    assert all(f"{name.rsplit('_', 1)[1].removesuffix('.png')} · {cell}" in t for name, t in panels.items())
