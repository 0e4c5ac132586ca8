"""The docs site builds in strict mode (a broken link, a page missing from the nav or a bad API
reference fails it), and the Python examples of the README, the first tutorial and the how-to on
adding a controller run."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _mkdocs(config: Path, site: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(config),
                           "--site-dir", str(site)], cwd=config.parent, capture_output=True, text=True,
                          timeout=240, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})


def test_the_site_builds_in_strict_mode(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    result = _mkdocs(ROOT / "mkdocs.yml", tmp_path / "site")
    assert result.returncode == 0, result.stderr[-4000:]
    for page in ("reference/cli/index.html", "reference/ros-parameters/index.html", "reference/api/control/index.html"):
        assert (tmp_path / "site" / page).exists(), page
    cli = (tmp_path / "site" / "reference/cli/index.html").read_text()
    assert cli.count("usage: ddmpc") >= 7          # ddmpc and every subcommand, from the parser


def test_a_broken_link_or_a_page_missing_from_the_nav_fails_the_build(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    copy = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", copy / "docs")
    shutil.copy(ROOT / "mkdocs.yml", copy / "mkdocs.yml")
    (copy / "src").symlink_to(ROOT / "src")
    index = copy / "docs" / "index.md"
    index.write_text(index.read_text() + "\n[gone](how-to/no-such-page.md)\n")
    (copy / "docs" / "orphan.md").write_text("# In no nav\n")
    result = _mkdocs(copy / "mkdocs.yml", tmp_path / "site")
    assert result.returncode != 0
    assert "no-such-page.md" in result.stderr and "orphan.md" in result.stderr


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("doc", ["README.md", "docs/tutorials/first-tracking-loop.md",
                                 "docs/how-to/adding-a-controller.md"])
def test_the_python_example_runs(doc, capsys):
    from ddmpc.control.registry import CONTROLLERS

    block = _python_blocks(ROOT / doc)[0]
    registered = dict(CONTROLLERS)
    try:
        exec(compile(block, doc, "exec"), {"__name__": "__doc_example__"})
    finally:                          # an example's registration must not leak into later tests
        CONTROLLERS.clear()
        CONTROLLERS.update(registered)
    value = float(capsys.readouterr().out.strip().splitlines()[-1])
    assert 0.0 < value < 0.1          # an RMS cross-track error in metres


def test_the_added_controller_is_the_one_that_ran(capsys):
    """The how-to's example drives the sine with its own controller, not the scenario's MPC,
    and its registration is gone afterwards."""
    from ddmpc.control.registry import CONTROLLERS

    doc = "docs/how-to/adding-a-controller.md"
    registered, scope = dict(CONTROLLERS), {"__name__": "__doc_example__"}
    try:
        exec(compile(_python_blocks(ROOT / doc)[0], doc, "exec"), scope)
    finally:
        CONTROLLERS.clear()
        CONTROLLERS.update(registered)
    assert scope["run"].controller == "heading-p" and "heading-p" not in CONTROLLERS
    assert 0.0 < float(capsys.readouterr().out.strip().splitlines()[-1]) < 0.1


def test_a_results_page_is_rendered_from_its_committed_run():
    """The DynaBARN page's tables come from the committed --json of the run (docs/hooks/gen_results.py):
    each level's row shows that run's numbers, with its command and date."""
    import importlib.util
    import json

    spec = importlib.util.spec_from_file_location("gen_results", ROOT / "docs" / "hooks" / "gen_results.py")
    hook = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hook)
    path = ROOT / "docs" / "results" / "data" / "bench-dynabarn.json"
    data = json.loads(path.read_text())
    text = hook.on_page_markdown("x\n<!-- ddmpc-results: results/data/bench-dynabarn.json -->\ny",
                                 None, {"docs_dir": str(ROOT / "docs")}, None)
    easy = data["dynabarn"]["tracked"]["levels"]["easy"]
    lo, hi = hook.success_interval(round(easy["success_rate"] * easy["worlds"]), easy["worlds"])    # a run a world
    assert (f"| tracked, predicted | easy | {easy['worlds']} | {easy['success_rate']:.0%} ({lo:.0%}-{hi:.0%}) | "
            f"{easy['collisions']} |") in text
    assert data["meta"]["command"] in text and data["meta"]["date"] in text
    assert "<!-- ddmpc-results" not in text
    # a run over seeds: its runs, not its worlds, and the interval it stored
    level = {"worlds": 10, "runs": 20, "success_rate": 0.55, "success_interval": [0.342, 0.742], "collisions": 9,
             "timeouts": 0, "mean_score": 0.2, "mean_time_s": 30.0}
    seeded = {"dynabarn": {**data["dynabarn"], "tracked": {**data["dynabarn"]["tracked"], "levels": {"hard": level}}},
              "meta": data["meta"]}
    assert "| tracked, predicted | hard | 20 | 55% (34%-74%) | 9 |" in hook.dynabarn_tables(seeded)


def test_the_navigation_tutorials_example_arrives(capsys):
    """The navigation tutorial's Python example: the TIAGo base crosses its random grid (success,
    a cross-track error in metres, a clearance above zero)."""
    doc = "docs/tutorials/navigation.md"
    exec(compile(_python_blocks(ROOT / doc)[0], doc, "exec"), {"__name__": "__doc_example__"})
    success, rms_m, clearance_m = capsys.readouterr().out.split()[-3:]
    assert success == "True" and 0.0 < float(rms_m) < 0.5 and float(clearance_m) > 0.0
