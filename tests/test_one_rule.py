"""Each rule of the house is written once: a grep over the source that fails when one is written again."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from windplan.flight.geofence import DEFAULT_MARGIN_M

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted([*(ROOT / "src" / "windplan").rglob("*.py"), *(ROOT / "bench").glob("*.py")])

#: pattern -> the one file allowed to hold it (paths relative to the repository), and why it is the rule.
RULES = {
    r"\b9\.81\b": ({"src/windplan/conventions.py"}, "gravity: conventions.GRAVITY"),
    r"w1=0(\.0)?, w4=0": ({"src/windplan/challenge/weights.py"}, "the flow-naive rule: ChallengeWeights.flow_naive"),
    r"\+ 0\.5\) ?\*": ({"src/windplan/conventions.py",
                        # the model stage's own (torch heights; figure titles), another engineer's work
                        "src/windplan/model/schema.py", "src/windplan/model/figures.py"},
                       "cell centres: conventions.cell_centres / cell_centre"),
    r"\"windplan_version\"": ({"src/windplan/model/schema.py"}, "the checkpoint description: describe_checkpoint"),
    r"\(\"nl2\", None\)": ({"src/windplan/model/metrics.py"}, "the per-channel nL2: channel_nl2"),
    r"\"centre_xy\" in": ({"src/windplan/geometry/frame.py"}, "is this a map tile: geometry.frame.is_tile"),
    r"geofence_margin_m: float = [0-9]": (set(), "the geofence default: flight.geofence.DEFAULT_MARGIN_M"),
    r"initialize_config_dir\(": ({"src/windplan/tasks/__init__.py"}, "composing a config: windplan.tasks.compose"),
}


def _holders(pattern: str) -> set[str]:
    rx = re.compile(pattern)
    return {str(p.relative_to(ROOT)) for p in SOURCES if rx.search(p.read_text())}


def test_every_rule_is_written_once():
    broken = {why: sorted(_holders(pattern) - allowed) for pattern, (allowed, why) in RULES.items()}
    assert {why: files for why, files in broken.items() if files} == {}


def test_the_rules_are_where_they_say():
    for pattern, (allowed, _) in RULES.items():
        assert _holders(pattern) <= allowed
    assert _holders(r"\b9\.81\b") == {"src/windplan/conventions.py"}  # the greps see the one place


def test_fly_py_s_geofence_default_is_the_backends():
    assert yaml.safe_load((ROOT / "conf" / "fly.yaml").read_text())["geofence_margin_m"] == DEFAULT_MARGIN_M
