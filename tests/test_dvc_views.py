"""DVC's views read at a glance: `dvc plots show` draws offline (its page, vega/plots.html, set in
.dvc/config, loads vega, vega-lite and vega-embed from vega/node_modules, installed from
vega/package-lock.json by scripts/setup-env.sh, never from a CDN), the manual's `dvc exp show`
command fits 200 columns and its stage graph (docs/reproduce.md) is what `dvc dag --md` prints.

The browser test is skipped where Chromium, its driver or the installed libraries are missing,
unless ``TACTILEGCN_REQUIRE_BROWSER`` is set (``.ci/run`` sets it).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from configobj import ConfigObj
from test_mlflow_ui import CHROMIUM, DRIVER, browser  # noqa: F401 (the fixture)

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "vega" / "plots.html"
LIBRARIES = ("vega", "vega-lite", "vega-embed")  # the order the page must load them in
SCRIPT = re.compile(r"<script\b([^>]*)>", re.IGNORECASE)
SRC = re.compile(r"""\bsrc\s*=\s*["']?([^"'\s>]+)""", re.IGNORECASE)


def script_sources(html: str) -> list[str]:
    """The ``src`` of every ``<script>`` tag, in page order (inline scripts have none)."""
    return [m.group(1) for tag in SCRIPT.finditer(html) if (m := SRC.search(tag.group(1)))]


def test_script_sources_reads_every_form_of_src():
    html = (
        '<script src="a.js"></script><SCRIPT type="x" SRC=\'https://cdn/b.js\'></SCRIPT>'
        "<script>var src = 1;</script><script src=//cdn/c.js></script>"
    )
    assert script_sources(html) == ["a.js", "https://cdn/b.js", "//cdn/c.js"]


def test_the_page_template_loads_the_pinned_libraries_locally():
    html = TEMPLATE.read_text()
    sources = script_sources(html)
    # what DVC's own page loads (dvc_render's VegaRenderer.SCRIPTS) comes from jsdelivr
    assert not [s for s in sources if re.match(r"(https?:)?//", s, re.IGNORECASE)], sources
    # relative to the page DVC writes, dvc_plots/index.html at the repository root
    page_dir = REPO / "dvc_plots"
    targets = [(page_dir / s).resolve().relative_to(REPO).as_posix() for s in sources]
    assert targets == [f"vega/node_modules/{lib}/build/{lib}.min.js" for lib in LIBRARIES]
    # DVC replaces every {scripts} with its CDN tags and needs {plot_divs} (once: replace is global)
    assert "{scripts}" not in html and html.count("{plot_divs}") == 1

    package = json.loads((REPO / "vega" / "package.json").read_text())
    lock = json.loads((REPO / "vega" / "package-lock.json").read_text())
    assert set(package["dependencies"]) == set(LIBRARIES)
    for lib, version in package["dependencies"].items():
        assert re.fullmatch(r"\d+\.\d+\.\d+", version), (lib, version)  # pinned exactly
        assert lock["packages"][f"node_modules/{lib}"]["version"] == version, lib
    assert lock["packages"][""]["dependencies"] == package["dependencies"]


def test_dvc_config_names_the_page_template():
    config = ConfigObj(str(REPO / ".dvc" / "config"))
    # DVC reads a relative plots.html_template from the .dvc folder (dvc.commands.plots)
    assert (REPO / ".dvc" / config["plots"]["html_template"]).resolve() == TEMPLATE
    assert "out_dir" not in config["plots"]  # the page's relative paths assume dvc_plots/


def scratch_repo(tmp_path: Path, repo_root: Path, libraries: bool) -> Path:
    """What `dvc plots show` reads, copied: dvc.yaml, params.yaml, .dvc/config, the page, the plot
    templates (vega/templates/) and the committed points tables; the installed libraries linked,
    not copied (47 MB)."""
    root = tmp_path / ("with" if libraries else "without")
    templates = [p.relative_to(repo_root) for p in (repo_root / "vega" / "templates").glob("*")]
    for rel in ("dvc.yaml", "params.yaml", ".dvc/config", "vega/plots.html", *templates):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(repo_root / rel, root / rel)
    for points in repo_root.glob("results/*/points.csv"):
        rel = points.relative_to(repo_root)
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(points, root / rel)
    if libraries:
        (root / "vega" / "node_modules").symlink_to(repo_root / "vega" / "node_modules")
    subprocess.run(["git", "init", "-q"], cwd=root, check=True)
    return root


def dvc(root: Path, *args: str) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", "dvc", *args], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def dvc_plots_show(root: Path) -> str:
    assert dvc(root, "plots", "show").strip() == (root / "dvc_plots" / "index.html").as_uri()
    return (root / "dvc_plots" / "index.html").read_text()


# every error the page raises, scripts that failed to load included (capture phase)
RECORD_ERRORS = """
window.pageErrors = [];
window.addEventListener("error", function (e) {
  window.pageErrors.push(e.message || ("failed to load " + (e.target.src || e.target.tagName)));
}, true);
window.addEventListener("unhandledrejection", function (e) {
  window.pageErrors.push("unhandled rejection: " + e.reason);
});
var consoleError = console.error;
console.error = function () {
  window.pageErrors.push(Array.prototype.join.call(arguments, " "));
  consoleError.apply(console, arguments);
};
"""

# per plot (DVC's div of each dvc.yaml plot): the canvas vega-embed drew and its inked pixels
DRAWN = """
return Array.from(document.querySelectorAll("body > div[id]")).map(function (div) {
  var canvas = div.querySelector("canvas");
  if (!canvas || !canvas.width) return [div.id, 0];
  var data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  var inked = 0;
  for (var i = 3; i < data.length; i += 4) if (data[i] > 0) inked++;
  return [div.id, inked];
});
"""


@pytest.mark.slow
def test_dvc_plots_show_draws_offline_in_a_browser(repo_root, tmp_path, request):
    from selenium.webdriver.support.ui import WebDriverWait

    installed = (repo_root / "vega" / "node_modules" / ".tactilegcn-lock-stamp").is_file()
    if not (CHROMIUM and DRIVER and installed):
        if os.environ.get("TACTILEGCN_REQUIRE_BROWSER"):
            pytest.fail("the browser test needs chromium, chromedriver and vega/node_modules")
        pytest.skip("no chromium + chromedriver, or vega/node_modules not installed (npm)")
    root = scratch_repo(tmp_path, repo_root, libraries=True)
    html = dvc_plots_show(root)
    assert not [s for s in script_sources(html) if "//" in s], script_sources(html)
    assert html.count("vegaEmbed(") == 2  # the two plots of dvc.yaml

    driver = request.getfixturevalue("browser")
    driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": RECORD_ERRORS})
    # nothing beyond the file system: any request to a network address fails
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd("Network.setBlockedURLs", {"urls": ["http://*", "https://*"]})
    driver.get((root / "dvc_plots" / "index.html").as_uri())

    def drawn(d):
        plots = d.execute_script(DRAWN)
        return plots if len(plots) == 2 and all(inked > 1000 for _, inked in plots) else False

    WebDriverWait(driver, 30).until(drawn)
    driver.save_screenshot(str(tmp_path / "plots.png"))
    assert driver.execute_script("return window.pageErrors") == []
    assert driver.execute_script("return typeof vega.version") == "string"

    # without the installed libraries the page says what to run, and raises nothing
    bare = scratch_repo(tmp_path, repo_root, libraries=False)
    dvc_plots_show(bare)
    driver.get((bare / "dvc_plots" / "index.html").as_uri())
    note = WebDriverWait(driver, 10).until(lambda d: d.find_elements("id", "vega-missing"))
    assert "scripts/setup-env.sh" in note[0].text and "npm" in note[0].text
    errors = driver.execute_script("return window.pageErrors")
    assert len(errors) == 3 and all(e.startswith("failed to load ") for e in errors), errors


def readme_block(readme: str, language: str) -> str:
    (block,) = re.findall(rf"^```{language}\n(.*?)^```$", readme, flags=re.M | re.S)
    return block


def test_readme_shows_the_stage_graph_dvc_dag_prints(repo_root):
    printed = dvc(repo_root, "dag", "--md")
    block = readme_block((repo_root / "docs" / "reproduce.md").read_text(), "mermaid")
    assert f"```mermaid\n{block}```\n" == printed
    assert 'node3["download"]' in block and "node3-->node5" in block  # download feeds graphs


def readme_exp_show(readme: str) -> list[str]:
    """README's `dvc exp show ...` line, split as the shell splits it."""
    (line,) = re.findall(r"^dvc exp show .*$", readme, flags=re.M)
    return shlex.split(line)[1:]


def lowered(tree: dict) -> dict:
    """Every float of a headline one hundredth lower."""
    return {k: v - 0.01 if isinstance(v, float) else v for k, v in tree.items()}


def md_rows(table: str) -> list[list[str]]:
    lines = [line for line in table.strip().splitlines() if not line.startswith("|--")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines]


@pytest.mark.slow
def test_readme_exp_show_fits_200_columns(repo_root, tmp_path):
    """In a clone, what an experiment leaves in the workspace (other epochs, every headline
    number changed, a changed dep hash in dvc.lock) against the commit: README's command shows
    the changed param and the two test accuracies, nothing else."""
    command = readme_exp_show((repo_root / "docs" / "reproduce.md").read_text())
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(repo_root), str(clone)], check=True)
    params = (clone / "params.yaml").read_text()
    epochs = re.search(r"^train:\n(?:  .*\n)*?  epochs: (\d+)$", params, flags=re.M)
    (clone / "params.yaml").write_text(params[: epochs.start(1)] + "16" + params[epochs.end(1) :])
    heads = [*clone.glob("results/*/headline.json"), clone / "reports" / "headline.json"]
    for head in heads:
        head.write_text(json.dumps(lowered(json.loads(head.read_text()))))
    lock = (clone / "dvc.lock").read_text()
    dep = re.compile(r"(path: results/generalization/metrics\.json\n\s+hash: md5\n\s+md5: )\w+")
    assert len(dep.findall(lock)) >= 2
    (clone / "dvc.lock").write_text(dep.sub(r"\g<1>" + "f" * 32, lock))  # a hex digest

    table = dvc(clone, *command, "--md")
    assert max(len(line) for line in table.splitlines()) <= 200, table
    header, workspace, commit = md_rows(table)
    assert header == [
        "Experiment",
        "Created",
        "results/generalization/headline.json:test",
        "results/generalization/headline.json:repro",
        "train.epochs",
    ], table
    gen = json.loads((repo_root / "results/generalization/metrics.json").read_text())
    want = [gen[m]["test"]["all"]["ensemble"]["acc"] for m in ("champion", "reproduction")]
    assert [float(v) for v in workspace[2:4]] == pytest.approx([w - 0.01 for w in want], abs=1e-5)
    assert [float(v) for v in commit[2:4]] == pytest.approx(want, abs=1e-5)
    assert (workspace[0], workspace[4], commit[4]) == ("workspace", "16", epochs[1])
