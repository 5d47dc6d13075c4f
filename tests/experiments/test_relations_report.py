"""The report's "Relation sets" section: each variant's relation set, found in its runs,
and every set's edge counts."""

from __future__ import annotations

import json
from pathlib import Path

from mjnav.experiments.reports.relations import relations_section, variant_relations
from mjnav.experiments.reports.report import ReportSpec, write_report
from mjnav.world.graph import RELATION_SETS


def _config(seed: Path, relations: str | list[str], view: int = 7) -> None:
    seed.mkdir(parents=True, exist_ok=True)
    config = {"env": {"view": view}, "policy": {"view": view, "relations": relations}}
    (seed / "config.json").write_text(json.dumps(config))


def _probes(seed: Path, summary: dict) -> None:
    (seed / "analysis").mkdir(parents=True, exist_ok=True)
    (seed / "analysis" / "probes.json").write_text(json.dumps({"abstraction": summary}))


def _run(tmp_path: Path) -> tuple[Path, dict]:
    run = tmp_path / "fig4"
    _config(run / "local8" / "seed_0", "local8")
    _config(run / "remote4_star" / "seed_0", "remote4_star")
    # a reused variant: no config.json here, its probes name the relations only
    histogram = [0] * 50  # 49 nodes: 0..49 removed
    _probes(
        run / "all14" / "seed_0",
        {"relations": list(RELATION_SETS["all14"]), "nodes_removed_histogram": histogram},
    )
    # one reused from a run beside this one
    _config(tmp_path / "other" / "remote4" / "seed_1", "remote4")
    (run / "remote4" / "seed_1").mkdir(parents=True)
    meta = {
        "variants": ["local8", "remote4", "all14", "remote4_star"],
        "policies": {"all14": "elsewhere/mlp", "remote4": "other/remote4"},
    }
    return run, meta


def test_each_variants_relations_come_from_its_configs_probes_or_reused_run(tmp_path):
    run, meta = _run(tmp_path)
    assert variant_relations(run, meta) == {
        "local8": ("local8", 7),
        "remote4": ("remote4", 7),
        "all14": ("all14", 7),
        "remote4_star": ("remote4_star", 7),
    }
    # probes that name their set keep a star apart from remote4, whose relations it shares
    _probes(
        run / "star_mlp" / "seed_0",
        {
            "relations": list(RELATION_SETS["remote4"]),
            "relation_set": "remote4_star",
            "nodes_removed_histogram": [0] * 26,
        },
    )
    found = variant_relations(run, {"variants": ["star_mlp"]})
    assert found == {"star_mlp": ("remote4_star", 5)}


def test_the_section_lists_every_set_with_its_edge_counts(tmp_path):
    run, meta = _run(tmp_path)
    lines = relations_section(run, meta)
    text = "\n".join(lines)
    assert lines[0] == "## Relation sets"
    rows = {line.split(" | ")[0].strip("| `"): line for line in lines if line.startswith("| `")}
    assert rows["local8"] == "| `local8` | `local8` | 8 | 312 | 16 | 296 | 49.9 |"
    assert rows["remote4"] == "| `remote4` | `remote4` | 4 | 4,116 | 168 | 3,948 | 128.3 |"
    assert rows["all14"] == "| `all14` | `all14` | 14 | 5,328 | 224 | 5,104 | 220.1 |"
    assert rows["remote4_star"] == "| `remote4_star` | `remote4_star` | 4 | 168 | 168 | 0 | 25.9 |"
    assert "| right | – | 1,029 | 1,029 | 42 |" in text
    assert "| aligned | – | – | 588 | – |" in text
    # the whole report carries it (all14 from its config here: fake probes would not render)
    _config(run / "all14" / "seed_0", "all14")
    (run / "all14" / "seed_0" / "analysis" / "probes.json").unlink()
    write_report(run, ReportSpec(title="fig4", meta=meta))
    report = (run / "report.md").read_text()
    assert (
        "## Relation sets" in report and "| `remote4_star` | `remote4_star` | 4 | 168 |" in report
    )


def test_no_section_when_the_variants_share_their_relations(tmp_path):
    run = tmp_path / "fig2"
    for variant in ("none", "mlp"):
        _config(run / variant / "seed_0", "all14")
    assert relations_section(run, {"variants": ["none", "mlp"]}) == []
    # a list of names is a set of its own
    _config(run / "listed" / "seed_0", ["right", "left"], view=3)
    lines = relations_section(run, {"variants": ["none", "listed"]})
    assert "| list: right, left | `listed` | 2 | 54 | 12 | 42 | 10.4 |" in lines  # 2 × 27
