"""The solved notebooks in JupyterLab, in a real browser: each one opened in headless Chromium, Run All,
no error output in any cell, the widgets driven by clicks, and a screenshot per notebook under build/browser/.

    ./dev browser [01_mdp ...]     (CI: .ci/run, after ./dev test)

Needs Debian's `chromium` (/usr/bin/chromium; .ci/run installs it) and Playwright (the `test` extra); no
browser is downloaded. Runs in fast mode (COURSE_FAST=1), like the nbval run of ./dev test.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from playwright.sync_api import Page, sync_playwright

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "build" / "browser"
CHROMIUM = os.environ.get("COURSE_CHROMIUM", "/usr/bin/chromium")
RUN_ALL_TIMEOUT_S = 600  # per notebook; fast mode needs a few minutes at most


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_lab(root: Path, port: int, token: str) -> subprocess.Popen:
    env = dict(os.environ, COURSE_FAST="1", COURSE_PROGRESS="0")
    cmd = [str(Path(sys.executable).parent / "jupyter"), "lab", "--no-browser", f"--port={port}",
           "--ip=127.0.0.1", f"--IdentityProvider.token={token}", f"--notebook-dir={root}",
           "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    if os.geteuid() == 0:
        cmd.append("--allow-root")
    log = open(OUT / "jupyterlab.log", "w")
    lab = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return lab
        except OSError:
            time.sleep(0.5)
    lab.terminate()
    raise SystemExit(f"JupyterLab did not start on port {port}; see {OUT / 'jupyterlab.log'}")


def run_all(page: Page, url: str, name: str) -> None:
    page.goto(url)
    page.wait_for_selector(".jp-Notebook", timeout=120_000)
    select = page.locator(".jp-Dialog button:has-text('Select')")  # "Select Kernel", if JupyterLab asks
    try:
        select.wait_for(timeout=10_000)
        select.click()
    except Exception:  # noqa: BLE001 -- no dialog: the kernel started by itself
        pass
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=300_000)
    page.click(".lm-MenuBar-itemLabel:text-is('Run')")
    page.click(".lm-Menu-itemLabel:text-is('Run All Cells')")
    page.wait_for_timeout(2_000)
    deadline = time.monotonic() + RUN_ALL_TIMEOUT_S
    while time.monotonic() < deadline:  # done when the kernel is idle and no prompt shows [*]
        busy = page.locator(".jp-InputPrompt:has-text('[*]')").count()
        if not busy and page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").count():
            break
        page.wait_for_timeout(1_000)
    else:
        raise AssertionError(f"{name}: Run All did not finish within {RUN_ALL_TIMEOUT_S} s")
    page.keyboard.press("Control+s")
    page.wait_for_timeout(1_500)


def errors_in(path: Path) -> list[str]:
    """Error outputs of the saved notebook, and code cells that never ran."""
    nb = json.loads(path.read_text())
    bad = [f"cell {i + 1} did not run" for i, cell in enumerate(nb["cells"])
           if cell["cell_type"] == "code" and cell["source"] and not cell.get("execution_count")]
    for i, cell in enumerate(nb["cells"]):
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error":
                bad.append(f"cell {i + 1}: {out.get('ename')}: {out.get('evalue')}")
    return bad


def drive_value_iteration_explorer(page: Page) -> None:
    """01's explorer: the Step button and the gamma slider must each change the heat map."""
    widget = page.locator(".widget-vbox:has(button:has-text('Step'))").first
    widget.scroll_into_view_if_needed()
    image = widget.locator(".jp-OutputArea-output img").first
    image.wait_for(timeout=60_000)

    def picture() -> str:
        return image.get_attribute("src") or ""

    def changed(before: str, what: str) -> None:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if picture() != before:
                return
            page.wait_for_timeout(300)
        raise AssertionError(f"01_mdp: the heat map did not change after {what}")

    before = picture()
    widget.locator("button:has-text('Step')").click()
    changed(before, "a click on Step")
    before = picture()
    handle = widget.locator(".widget-slider:has-text('gamma') .noUi-handle, "
                            ".widget-hslider:has-text('gamma') .noUi-handle").first
    handle.click()
    for _ in range(10):  # ten steps of 0.01 down: gamma 0.9 -> 0.8
        handle.press("ArrowLeft")
    changed(before, "moving the gamma slider")


def drive_boltzmann_explorer(page: Page) -> None:
    """08's explorer: moving the alpha slider must redraw the Boltzmann target and its best squashed Gaussian."""
    widget = page.locator(".widget-vbox:has(.widget-slider:has-text('alpha')), "
                          ".widget-vbox:has(.widget-hslider:has-text('alpha'))").first
    widget.scroll_into_view_if_needed()
    image = widget.locator(".jp-OutputArea-output img").first
    image.wait_for(timeout=60_000)
    before = image.get_attribute("src") or ""
    handle = widget.locator(".widget-slider:has-text('alpha') .noUi-handle, "
                            ".widget-hslider:has-text('alpha') .noUi-handle").first
    handle.click()
    for _ in range(10):  # ten steps of 0.05 in log10: alpha 0.3 -> about 0.95
        handle.press("ArrowRight")
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if (image.get_attribute("src") or "") != before:
            return
        page.wait_for_timeout(300)
    raise AssertionError("08_sac: the Boltzmann plot did not change after moving the alpha slider")


WIDGETS = {"01_mdp": drive_value_iteration_explorer, "08_sac": drive_boltzmann_explorer}


def main(only: list[str]) -> int:
    start = time.monotonic()
    shutil.rmtree(OUT, ignore_errors=True)
    OUT.mkdir(parents=True)
    nbs = OUT / "notebooks"
    subprocess.run([str(Path(sys.executable).parent / "grader"), "solve", "--out", str(nbs)], check=True,
                   stdout=subprocess.DEVNULL)
    port, token = free_port(), secrets.token_hex(16)
    lab = start_lab(nbs, port, token)
    failures: list[str] = []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            api = f"http://127.0.0.1:{port}/api/kernels"
            # the course's settings override (./dev setup installs jupyter/overrides.json): no news pop-up
            settings = page.request.get(f"http://127.0.0.1:{port}/lab/api/settings/"
                                        f"@jupyterlab/apputils-extension:notification?token={token}").json()
            defaults = {k: v.get("default") for k, v in settings["schema"]["properties"].items()}
            if (defaults.get("fetchNews"), defaults.get("checkForUpdates")) != ("false", False):
                failures.append(f"JupyterLab's news pop-up is not turned off: {defaults}")
            for path in sorted(nbs.glob("[0-9][0-9]_*.ipynb")):
                if only and path.stem not in only:
                    continue
                tick = time.monotonic()
                try:
                    # ?reset: a fresh workspace, so that only this notebook is open
                    run_all(page, f"http://127.0.0.1:{port}/lab/tree/{path.name}?reset&token={token}", path.stem)
                    failures += [f"{path.stem}, {e}" for e in errors_in(path)]
                    if path.stem in WIDGETS:
                        WIDGETS[path.stem](page)
                except Exception as exc:  # noqa: BLE001 -- report every notebook, then fail
                    failures.append(f"{path.stem}: {type(exc).__name__}: {exc}".splitlines()[0])
                page.screenshot(path=str(OUT / f"{path.stem}.png"), full_page=False)
                print(f"{path.stem}: {time.monotonic() - tick:.0f} s, screenshot {OUT / (path.stem + '.png')}")
                for kernel in page.request.get(f"{api}?token={token}").json():  # free the CPU for the next one
                    page.request.delete(f"{api}/{kernel['id']}?token={token}")
            browser.close()
    finally:
        lab.terminate()
        lab.wait(timeout=30)
    print(f"browser test wall time: {time.monotonic() - start:.0f} s")
    for f in failures:
        print("FAIL", f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))  # optional: notebook names (01_mdp ...) to run only those
