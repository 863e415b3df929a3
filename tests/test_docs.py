"""README.md and docs/: a short entry point whose links, commands and config names all exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md")), *sorted((ROOT / "data").rglob("*.md"))]
MAX_README_LINES = 200

FENCE = re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE)
CODE_SPAN = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.MULTILINE)
# Hydra config groups that the docs select by name (group=option), each a conf/<group>/<option>.yaml.
GROUPS = ("backend", "challenge", "vehicle", "scenario", "experiment", "model", "campaign", "logger",
          "trainer", "data", "debug", "hparams_search", "cfd/engine")
CHOICE = re.compile(r"(?<![\w./+-])(" + "|".join(map(re.escape, GROUPS)) + r")=([A-Za-z_][\w|]*)")


def _prose(text: str) -> str:
    """The text without fenced code blocks and inline code, where brackets are not links."""
    return CODE_SPAN.sub("", FENCE.sub("", text))


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(FENCE.sub("", page.read_text(encoding="utf-8"))):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _links(page: Path) -> list[str]:
    return [t for t in LINK.findall(_prose(page.read_text(encoding="utf-8")))
            if not re.match(r"^[a-z][a-z0-9+.-]*:", t)]  # http:, https:, mailto: are not files


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_at_a_file_and_heading_that_exist(page):
    broken = []
    for target in _links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target} (no file {file.relative_to(ROOT) if ROOT in file.parents else file})")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            broken.append(f"{target} (no heading #{anchor} in {file.relative_to(ROOT)})")
    assert not broken, f"{page.relative_to(ROOT)}: broken links: {broken}"


def test_the_readme_is_a_short_entry_point_with_its_figure():
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= MAX_README_LINES, f"README.md has {len(lines)} lines, at most {MAX_README_LINES}"
    images = [t for t in _links(README) if t.lower().endswith((".png", ".svg", ".jpg", ".gif"))]
    assert images, "README.md shows no figure"
    for page in ("geometry", "cfd", "surrogate", "planning", "flight", "city", "benchmarks"):
        assert f"docs/{page}.md" in _links(README), f"README.md does not link docs/{page}.md"


def test_ci_runs_the_readme_test_command_verbatim():
    text = README.read_text(encoding="utf-8")
    commands = [c for c in re.findall(r"```bash\n(.*?)```", text, re.DOTALL) if "python -m pytest" in c]
    assert len(commands) == 1, "README.md should give exactly one test command"
    command = commands[0].strip()
    assert command.startswith("pip install torch==2.13.0 && pip install -e "), command
    ci = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert command in ci, f".ci/run does not run the README's test command {command!r}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_config_choice_named_in_the_docs_exists(page):
    missing = []
    for group, options in CHOICE.findall(page.read_text(encoding="utf-8")):
        for option in options.split("|"):
            if option and option not in {"null", "true", "false"} and not (ROOT / "conf" / group / f"{option}.yaml").exists():
                missing.append(f"{group}={option}")
    assert not missing, f"{page.relative_to(ROOT)} names config options that conf/ lacks: {sorted(set(missing))}"
