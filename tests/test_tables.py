"""The paper's tables: each row's preset has the components its label names, and the side-by-side markdown."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from neusis.bench_figures import found_curve
from neusis.bench_stats import METRICS
from neusis.cli import main
from neusis.run_cli import write_bench
from neusis.run_config import PRESETS
from neusis.tables import TABLES, side_by_side, table


def test_every_row_names_a_preset_and_gives_a_figure_per_column() -> None:
    assert sorted(TABLES) == [1, 2, 3, 4]
    for t in TABLES.values():
        assert all(c in METRICS for c in t.columns)
        for r in t.rows:
            assert r.preset in PRESETS, r.preset
            assert len(r.paper) == len(t.columns), (t.number, r.label)
    with pytest.raises(ValueError, match="one of the paper's tables"):
        table(5)


def _parts(preset: str) -> dict[str, object]:
    c = PRESETS[preset]
    b = c.tool_config().backends
    return {"planner": c.planner, "wm": c.worldmodel.mode, "track": b["track"], "projection": b["project_to_3d"],
            "find": b["find"], "classify": b["classify_object_attributes"], "perception": c.perception}


@pytest.mark.parametrize("number", [1, 2, 3, 4])
def test_each_rows_preset_has_the_components_its_label_names(number: int) -> None:
    for r in TABLES[number].rows:
        p, label = _parts(r.preset), r.label
        if "Fields2Cover" in label:
            assert p["planner"] == "lawnmower", label
        if "SNaC" in label or number == 2:
            assert p["planner"] == "snac", label
        if "no world model" in label:
            assert p["wm"] == "none", label
        elif "world model" in label:
            assert p["wm"] == "bayesian", label
        if "YOLO-World" in label or "no SoTA VFMs" in label:
            assert (p["find"], p["classify"]) == ("classical", "zeroshot"), label
        if "GRiD" in label or label.startswith("SoTA VFMs"):
            assert p["find"] == "neural", label
        if "zero-shot" in label:
            assert p["classify"] == "zeroshot", label
        if "linear probing" in label or "GRiD" in label:
            assert p["classify"] == "neural", label
        if "no tracking" in label:
            assert p["track"] == "none", label
        elif "tracking" in label:
            assert p["track"] == "ocsort", label
        if "bbox" in label:
            assert p["projection"] == "bbox_center", label
        if "point cloud" in label:
            assert p["projection"] == "pointcloud", label
    if number == 3:
        assert [_parts(r.preset)["wm"] for r in TABLES[3].rows] == ["reasoning", "naive", "bayesian"]
    if number == 4:
        assert {_parts(r.preset)["perception"] for r in TABLES[4].rows} == {"oracle"}
        assert [_parts(r.preset)["planner"] for r in TABLES[4].rows] == [
            "lawnmower", "belief-greedy", "optimised-lawnmower", "snac"]


def _run(config: str, scenario: str, success: float, f1: float) -> dict:
    return {"config_name": config, "scenario": scenario, "status": "time_limit", "success_rate": success,
            "offline": {"f1": f1, "precision": f1, "recall": f1}, "online": {"f1": f1, "precision": f1, "recall": f1},
            "search_time_s": [30.0], "koz_violations": 0, "wall_s": 10.0}


def test_side_by_side_shows_ours_beside_the_papers_and_paired_differences(tmp_path: Path) -> None:
    runs = [_run("reasoning-only", "a", 0.5, 0.5), _run("reasoning-only", "b", 1.0, 1.0),
            _run("naive", "a", 0.5, 0.5), _run("naive", "b", 1.0, 1.0),
            _run("neusis", "a", 1.0, 1.0), _run("neusis", "b", 1.0, 1.0)]
    lines = side_by_side(TABLES[3], runs)
    text = "\n".join(lines)
    assert lines[0] == "## Table 3: ablation of the world model's information accumulation"
    assert "| world reasoning only | `reasoning-only` | 2 | 75.0 ± 317.8 | 48.7 |" in text
    assert "| + naive accumulation | world reasoning only | 2 | +0.0 ± 0.0 | -0.1 |" in text
    assert "| + Bayesian filtering (NEUSIS) | + naive accumulation | 2 | +25.0 ± 317.8 | +3.5 |" in text
    write_bench(runs, TABLES[3].presets, tmp_path, paper=TABLES[3])
    md = (tmp_path / "results.md").read_text()
    assert "## Table 3: ablation" in md
    header = (tmp_path / "results.csv").read_text().splitlines()[0]
    assert "precision offline" in header and "recall online" in header


def test_bench_table_takes_its_rows_and_refuses_configs_beside_it(tmp_path: Path, capsys) -> None:
    assert main(["bench", "--table", "3", "--configs", "neusis", "--suite", "smoke", "--out", str(tmp_path)]) == 2
    assert "--table gives the configurations" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", "--table", "7", "--suite", "smoke", "--out", str(tmp_path)])


def test_bench_figures_are_drawn_and_the_gallery_links_each_picture(tmp_path: Path) -> None:
    runs = []
    for i, (w, tod) in enumerate((("clear", "day"), ("fog", "dusk"))):
        for c in ("naive", "neusis"):
            r = {**_run(c, f"s{i}", 0.5 + 0.5 * i, 0.5), "weather": w, "time_of_day": tod, "eois": 2,
                 "mission_time_s": 300.0, "search_time_s": [40.0, 120.0 if i else None],
                 "oracle_search_time_s": [20.0, 60.0], "calibration": [(0.9, True), (0.05, False), (0.8, False)]}
            runs.append(r)
            pic = tmp_path / "runs" / c / f"s{i}" / "trajectory.png"
            pic.parent.mkdir(parents=True)
            pic.write_bytes(b"\x89PNG")
    write_bench(runs, ["naive", "neusis"], tmp_path)
    for name in ("conditions.png", "found_vs_time.png", "reliability.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG", name
    page = (tmp_path / "gallery.html").read_text()
    assert page.count("<img ") == 4 and 'src="runs/neusis/s1/trajectory.png"' in page
    md = (tmp_path / "results.md").read_text()
    assert "[gallery.html](gallery.html)" in md
    # per configuration 6 pairs: bins 0.0-0.1 (0.05, false) x2, 0.8-0.9 (0.8, false) x2, 0.9-1.0 (0.9, true) x2
    assert "| neusis | 6 | 2 | 0.3167 | 4 | 0.4500 |" in md  # (0.05 + 0.8 + 0.1) / 3; (0.8 + 0.1) / 2
    share = found_curve([[40.0, None], [40.0, 120.0]], 4, np.array([0.0, 40.0, 100.0, 120.0]))
    assert share.tolist() == [0.0, 0.5, 0.5, 0.75]
