"""The MLflow UI in a real browser (headless Chromium) over a ci-profile sweep's store.

Skipped where Chromium or its driver is missing, unless ``TACTILEGCN_REQUIRE_BROWSER`` is set
(``.ci/run`` sets it, after installing Debian's ``chromium`` and ``chromium-driver``). The
screenshots stay in the test's tmp dir (from_list.png, from_list_model_training.png, runs.png,
metrics.png, val_acc.png, artifact.png, charts.png).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mlflow
import pytest
from test_multirun import run_train
from test_serving import free_port
from test_tracking_server import SERVER_ENV

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    not (CHROMIUM and DRIVER) and not os.environ.get("TACTILEGCN_REQUIRE_BROWSER"),
    reason="no chromium + chromedriver (Debian: chromium chromium-driver)",
)


@contextlib.contextmanager
def mlflow_ui(uri: str, cwd: Path):
    """`mlflow ui` over the store ``uri`` on a free port, its log in ``cwd/ui.log``; its URL
    once /health answers."""
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"} | SERVER_ENV
    log = open(cwd / "ui.log", "w")  # noqa: SIM115 (the server writes it until teardown)
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri]
        + ["--host", "127.0.0.1", "--port", str(port)],
        cwd=cwd,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.time() + 180
        while True:
            try:
                urllib.request.urlopen(f"{url}/health", timeout=2)
                break
            except OSError:
                if server.poll() is not None or time.time() > deadline:
                    raise RuntimeError((cwd / "ui.log").read_text()[-3000:]) from None
                time.sleep(1)
        yield url
    finally:
        server.terminate()
        server.wait(timeout=30)
        log.close()


@pytest.fixture
def ui(repo_root, graph_root, tmp_path):
    """A 2-configuration sweep (ci profile, 2 epochs) and `mlflow ui` over its store."""
    run_train(
        repo_root, tmp_path, graph_root, "-m", "model.depth=1,2", "graph.k=0", "sweep.name=depth"
    )
    with mlflow_ui(f"sqlite:///{tmp_path}/mlflow.db", tmp_path) as url:
        yield url, tmp_path


@pytest.fixture
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--window-size=1600,1000",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def wait_for_text(driver, *texts, timeout=60):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    def shown(d):
        body = d.find_element(By.TAG_NAME, "body").text
        return body if all(t in body for t in texts) else False

    return WebDriverWait(driver, timeout).until(shown)


@pytest.mark.slow
def test_ui_shows_sweep_runs_summary_curves_and_learning_curve(ui, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    url, tmp = ui
    client = mlflow.MlflowClient(f"sqlite:///{tmp}/mlflow.db")
    exp = client.get_experiment_by_name("tactilegcn")
    runs = client.search_runs([exp.experiment_id])
    parent = next(r for r in runs if r.data.tags.get("tactilegcn.kind") == "sweep")
    child = next(r for r in runs if r.info.run_name == "depth2-k0")

    # a newcomer from the experiment list: the GenAI overview, then the header's switch
    browser.get(f"{url}/#/experiments")
    wait_for_text(browser, "tactilegcn")
    browser.find_elements(By.XPATH, "//a[normalize-space()='tactilegcn']")[0].click()
    wait_for_text(browser, "Send your first trace")  # MLflow 3.18's default workflow type, genai
    browser.save_screenshot(str(tmp / "from_list.png"))
    browser.find_elements(By.XPATH, "//*[normalize-space()='Model training']")[0].click()
    wait_for_text(browser, "Run Name", "depth")
    assert "workflowType=machine_learning" in browser.current_url
    browser.save_screenshot(str(tmp / "from_list_model_training.png"))

    # the runs table's address as docs/mlflow.md gives it, the sweep's parent run in it
    page = (REPO / "docs" / "mlflow.md").read_text()
    (path,) = re.findall(r"runs table is at\s+`(/#/experiments/<id>/runs\?\S+)`", page)
    browser.get(url + path.replace("<id>", exp.experiment_id))
    wait_for_text(browser, "Run Name", "depth")
    link = browser.find_element(By.XPATH, "//a[normalize-space()='depth']")
    row = link.find_element(By.XPATH, "./ancestor::div[@role='row'][1]")
    assert "depth1-k0" not in browser.find_element(By.TAG_NAME, "body").text  # nested, folded
    row.find_element(By.XPATH, ".//button[contains(@data-component-id, 'runnamecell')]").click()
    wait_for_text(browser, "depth1-k0", "depth2-k0")
    # MLflow's own Source and Dataset columns name the entry point and the training files
    wait_for_text(browser, "train.py", "bts3v2_palm_")
    browser.save_screenshot(str(tmp / "runs.png"))

    # a configuration run's metric charts: the fold-mean curves, no per-fold sections first
    browser.get(f"{url}/#/experiments/{exp.experiment_id}/runs/{child.info.run_id}/model-metrics")
    body = wait_for_text(browser, "train/loss")
    sections = re.findall(r"^([\w./-]+)\n\((\d+)\)$", body, flags=re.M)  # "val\n(7)"
    assert [name for name, _ in sections][:3] == ["time", "train", "val"], sections
    assert "fold/" not in body
    browser.save_screenshot(str(tmp / "metrics.png"))
    search = browser.find_element(By.XPATH, "//input[contains(@placeholder, 'Search metric')]")
    search.send_keys("val/acc")
    wait_for_text(browser, f"{child.info.run_name} (val/acc)")  # the curve's legend
    assert browser.find_elements(By.CSS_SELECTOR, "svg.main-svg"), "no chart drawn"
    browser.save_screenshot(str(tmp / "val_acc.png"))

    # its artifacts: the learning-curve figure opens as an image
    browser.get(f"{url}/#/experiments/{exp.experiment_id}/runs/{child.info.run_id}/artifacts")
    wait_for_text(browser, "learning_curve.png", "fold_curves.csv", "config.yaml")
    browser.find_elements(By.XPATH, "//*[normalize-space()='learning_curve.png']")[-1].click()

    def image(d):  # the preview: a blob: image as wide as the figure (6 in at 110 dpi)
        widths = [
            d.execute_script("return arguments[0].naturalWidth", i)
            for i in d.find_elements(By.TAG_NAME, "img")
            if (i.get_attribute("src") or "").startswith("blob:")
        ]
        return 660 in widths

    WebDriverWait(browser, 60).until(image)
    browser.save_screenshot(str(tmp / "artifact.png"))
    assert parent.info.status == "FINISHED"

    # the sweep in the chart view: its parent's own metrics (the best configuration) draw
    # charts, whether or not its configuration runs are unfolded; its overrides are its params
    assert parent.data.params["model.depth"] == "1,2"
    assert parent.data.params["best.model.depth"] in ("1", "2")
    assert {"best/acc_final", "sweep/runs"} <= set(parent.data.metrics)
    browser.get(
        f"{url}/#/experiments/{exp.experiment_id}/runs?workflowType=machine_learning"
        "&compareRunsMode=CHART"
    )
    wait_for_text(browser, "best/acc_final", "best/model.depth")  # the section "best", drawn
    WebDriverWait(browser, 60).until(lambda d: d.find_elements(By.CSS_SELECTOR, "svg.main-svg"))
    browser.save_screenshot(str(tmp / "charts.png"))


@pytest.fixture(scope="module")
def restored_ui(tmp_path_factory, project_copy):
    """`mlflow ui` over the store a fresh clone's `tactilegcn restore-runs` makes from the
    committed archives (the session's shared copy)."""
    tmp = tmp_path_factory.mktemp("restored_ui")
    uri = f"sqlite:///{project_copy(('store',))}/mlflow.db"
    with mlflow_ui(uri, tmp) as url:
        yield url, uri, tmp


@pytest.mark.slow
def test_the_reports_run_link_opens_the_runs_view_of_a_study_experiment(restored_ui, browser):
    """Over the committed archives: every experiment is described, no two top-level runs of one
    experiment share a name, and the report's first run link (the laptop depth sweep) opens the
    classic runs view (not GenAI) with the parent's params and metrics."""
    import collections

    from tactilegcn.report.provenance import run_experiment, run_link

    url, uri, tmp = restored_ui
    client = mlflow.MlflowClient(uri)
    for exp in client.search_experiments():
        if exp.name == "Default":
            continue
        assert exp.tags.get("mlflow.note.content"), exp.name
        top = [
            r.info.run_name
            for r in client.search_runs([exp.experiment_id], max_results=50_000)
            if "mlflow.parentRunId" not in r.data.tags
        ]
        assert [n for n, k in collections.Counter(top).items() if k > 1] == [], exp.name

    readme = (REPO / "reports" / "README.md").read_text()
    first = re.search(r"\(http://127\.0\.0\.1:5000/#/\S*?runs/([0-9a-f]{32})", readme).group(1)
    link = run_link(first, url, run_experiment(uri, first))
    target = re.search(r"\]\((\S+)\)$", link).group(1)
    assert f"/#/experiments/{run_experiment(uri, first)}/runs/{first}?" in target
    browser.get(target)
    body = wait_for_text(browser, "Parameters (", "Metrics (", "best/acc_final", "model.depth")
    assert "workflowType=machine_learning" in browser.current_url
    assert "Model registry" in body and "Observability" not in body  # the ML sidebar, not GenAI
    assert "Parameters (0)" not in body and "Metrics (0)" not in body
    browser.save_screenshot(str(tmp / "report_link.png"))
