"""The HTML reports in a real browser: headless Chromium (Debian's chromium and chromedriver,
driven by Selenium) opens each report that `robossis run`, `robossis sweep` and `robossis
fault-sweep` write, with no console message of any level, and a screenshot of the whole page
shows every plot drawn: each figure's box on the screenshot holds its lines or bars in colour,
not a blank or broken frame.

Needs /usr/bin/chromium and /usr/bin/chromedriver (scripts/test.sh installs them)."""
import io
import pathlib
import shutil
import subprocess

import numpy as np
import pytest
from PIL import Image

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WIDTH = 1400


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    for path in (CHROMIUM, CHROMEDRIVER):
        if not pathlib.Path(path).exists():
            pytest.fail(f"{path} is missing: install Debian's chromium and chromium-driver")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--hide-scrollbars", f"--window-size={WIDTH},1000",
                 f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def open_report(driver, path):
    """Load the page; return its console messages and a screenshot of the whole page."""
    driver.get(path.resolve().as_uri())
    messages = driver.get_log("browser")
    height = driver.execute_script("return document.documentElement.scrollHeight")
    driver.set_window_size(WIDTH, height + 200)
    shot = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    return messages, np.asarray(shot)


def coloured_share(pixels):
    """The share of pixels that are neither grey nor white: the plots' lines, points and bars."""
    p = pixels.astype(int)
    spread = p.max(axis=2) - p.min(axis=2)
    return float((spread > 60).mean())


def check_page(driver, path, figures_at_least, images=0):
    from selenium.webdriver.common.by import By

    messages, shot = open_report(driver, path)
    assert messages == [], f"{path.name}: console messages {messages}"
    figures = driver.find_elements(By.CSS_SELECTOR, "figure svg")
    assert len(figures) >= figures_at_least, f"{path.name}: {len(figures)} plots"
    ratio = driver.execute_script("return window.devicePixelRatio")
    for k, svg in enumerate(figures):
        r = svg.rect
        assert r["width"] > 300 and r["height"] > 150, f"{path.name}: plot {k} is {r}"
        box = shot[int(r["y"] * ratio):int((r["y"] + r["height"]) * ratio),
                   int(r["x"] * ratio):int((r["x"] + r["width"]) * ratio)]
        assert box.size > 0, f"{path.name}: plot {k} is outside the screenshot"
        share = coloured_share(box)
        assert share > 0.002, f"{path.name}: plot {k} shows no data ({share:.4f} coloured)"
    views = driver.find_elements(By.CSS_SELECTOR, "figure img")
    assert len(views) == images
    for img in views:
        assert driver.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img) > 0
    return shot


def test_the_run_report_loads_cleanly_and_shows_its_plots_and_views(browser, root, robossis_bin, tmp_path):
    html = tmp_path / "default.html"
    run = subprocess.run([str(robossis_bin), "run", "--quiet", "--report", str(tmp_path / "d.json"),
                          "--rrd", str(tmp_path / "d.rrd"), "--html", str(html)],
                         cwd=root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert f"html report: {html}" in run.stdout
    # Two effort plots, the load on the pins, two alignment plots; the two views.
    shot = check_page(browser, html, figures_at_least=5, images=2)
    Image.fromarray(shot).save(tmp_path / "default.png")
    text = html.read_text()
    assert "Passed:" in text and "[tolerance]" in text  # the verdict and the scenario's TOML


def test_a_failed_run_says_why_on_its_page(browser, root, robossis_bin, tmp_path):
    scenario = tmp_path / "tight.toml"
    scenario.write_text('description = "tolerance tighter than the twin reaches"\n'
                        "[tolerance]\ntranslation_mm = 0.001\n")
    html = tmp_path / "tight.html"
    run = subprocess.run([str(robossis_bin), "run", str(scenario), "--quiet",
                          "--report", str(tmp_path / "t.json"), "--rrd", str(tmp_path / "t.rrd"),
                          "--html", str(html)], cwd=root, capture_output=True, text=True)
    assert run.returncode == 1, run.stderr
    check_page(browser, html, figures_at_least=5, images=2)
    text = html.read_text()
    assert "Failed:" in text and "tolerance" in text


def test_the_sweep_report_shows_every_plot(browser, root, robossis_bin, tmp_path):
    out = tmp_path / "sweep"
    subprocess.run([str(robossis_bin), "sweep", "scenarios/sweeps/template_mismatch.toml", "--quiet",
                    "--out", str(out)], cwd=root, check=True, capture_output=True)
    svgs = sorted(out.glob("*.svg"))
    assert svgs
    check_page(browser, out / "report.html", figures_at_least=len(svgs))
    assert (out / "report.html").read_text().count("<svg") == len(svgs)


def test_the_fault_sweep_report_shows_its_verdicts(browser, root, robossis_bin, tmp_path):
    text = (root / "scenarios" / "fault_sweeps" / "default_reduction.toml").read_text()
    small = tmp_path / "small.toml"
    base = (root / "scenarios" / "fault_sweeps").resolve()
    lines = []
    for line in text.splitlines():
        if line.startswith("cases"):
            line = "cases = 7"
        if line.startswith("base"):
            value = line.split("=", 1)[1].strip().strip('"')
            line = f'base = "{(base / value).resolve()}"'
        lines.append(line)
    small.write_text("\n".join(lines) + "\n")
    out = tmp_path / "faults"
    subprocess.run([str(robossis_bin), "fault-sweep", str(small), "--quiet", "--out", str(out)],
                   cwd=root, check=True, capture_output=True)
    check_page(browser, out / "report.html", figures_at_least=1)
