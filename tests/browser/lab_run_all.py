"""The solved notebooks in JupyterLab, in a real browser: each one opened in headless Chromium, Run All,
no error output in any cell, the widgets driven by clicks, and a screenshot per notebook under build/browser/.

    ./dev browser                          every notebook, Run All (about 7 minutes)
    ./dev browser 01_mdp ...               those notebooks, Run All
    ./dev browser --to-widget 09_a2c_gae   that notebook's cells up to its widget, run in the browser
                                           ("Run All Above Selected Cell", then the widget's cell), and
                                           the widget driven; what CI does for the notebooks whose
                                           widget comes before their training runs
    ./dev browser --math                   every notebook opened, every formula typeset by MathJax without an
                                           error or an unknown macro (about 2 minutes; with names: first)
    ./dev browser --similarity-report      `grader similarity` on a cohort of three, its similarity.html
                                           opened from file:// and a pair shown side by side (seconds;
                                           alone, or after the notebooks named)

Needs Debian's `chromium` (/usr/bin/chromium; .ci/run installs it) and Playwright (the `test` extra); no
browser is downloaded. Runs in fast mode (COURSE_FAST=1), like the nbval run of ./dev test.
"""

from __future__ import annotations

import argparse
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
    open_notebook(page, url)
    menu(page, "Run All Cells")
    wait_idle(page, name)
    page.keyboard.press("Control+s")
    page.wait_for_timeout(1_500)


def open_notebook(page: Page, url: str) -> None:
    page.goto(url)
    page.wait_for_selector(".jp-Notebook", timeout=120_000)
    select = page.locator(".jp-Dialog button:has-text('Select')")  # "Select Kernel", if JupyterLab asks
    try:
        select.wait_for(timeout=10_000)
        select.click()
    except Exception:  # noqa: BLE001 -- no dialog: the kernel started by itself
        pass
    page.wait_for_selector(".jp-Notebook-ExecutionIndicator[data-status='idle']", timeout=300_000)


def wait_idle(page: Page, name: str) -> None:
    page.wait_for_timeout(2_000)
    deadline = time.monotonic() + RUN_ALL_TIMEOUT_S
    while time.monotonic() < deadline:  # done when the kernel is idle and no prompt shows [*]
        busy = page.locator(".jp-InputPrompt:has-text('[*]')").count()
        if not busy and page.locator(".jp-Notebook-ExecutionIndicator[data-status='idle']").count():
            return
        page.wait_for_timeout(1_000)
    raise AssertionError(f"{name}: the cells did not finish within {RUN_ALL_TIMEOUT_S} s")


MATH_ERRORS_JS = """() => [
    ...Array.from(document.querySelectorAll('mjx-merror')).map(e => e.getAttribute('data-mjx-error') || e.textContent),
    ...Array.from(document.querySelectorAll('mjx-assistive-mml mtext[mathcolor="red"]')).map(e => e.textContent),
]"""


def math_errors(page: Page, url: str) -> list[str]:
    """Every formula of the notebook that MathJax could not typeset: an error box, or an unknown macro
    (JupyterLab's MathJax shows one in red, e.g. ``\\simd``), after each markdown cell was scrolled into view."""
    page.goto(url)
    page.wait_for_selector(".jp-Notebook .jp-MarkdownCell", timeout=120_000)
    cells = page.locator(".jp-MarkdownCell")
    for i in range(cells.count()):
        cells.nth(i).scroll_into_view_if_needed()
    page.wait_for_timeout(1_500)  # MathJax typesets asynchronously
    return sorted(set(page.evaluate(MATH_ERRORS_JS)))


def menu(page: Page, item: str) -> None:
    page.click(".lm-MenuBar-itemLabel:text-is('Run')")
    page.click(f".lm-Menu-itemLabel:text-is('{item}')")


def run_to_widget(page: Page, url: str, path: Path, marker: str) -> int:
    """Select the cell whose code contains ``marker`` (the widget's call), run every cell above it and
    then that cell, from JupyterLab's Run menu; save. Returns the cell's index (from 0)."""
    cells = json.loads(path.read_text())["cells"]
    index = next(i for i, cell in enumerate(cells) if cell["cell_type"] == "code" and marker in "".join(cell["source"]))
    open_notebook(page, url)
    page.locator(".jp-Notebook .jp-Cell").first.click(position={"x": 4, "y": 4})  # the first cell, selected
    page.keyboard.press("Escape")  # command mode: the arrows move the selection
    for _ in range(index):
        page.keyboard.press("ArrowDown")
    active = page.locator(".jp-Notebook .jp-Cell.jp-mod-active .jp-InputArea")
    if marker not in active.inner_text():
        raise AssertionError(f"{path.stem}: could not select the cell with {marker!r}")
    menu(page, "Run All Above Selected Cell")
    wait_idle(page, path.stem)
    menu(page, "Run Selected Cell and Do not Advance")
    wait_idle(page, path.stem)
    page.keyboard.press("Control+s")
    page.wait_for_timeout(1_500)
    return index


def errors_in(path: Path, upto: int | None = None) -> list[str]:
    """Error outputs of the saved notebook, and code cells that never ran (up to cell ``upto``, counted
    from 0, if given)."""
    nb = json.loads(path.read_text())
    cells = nb["cells"] if upto is None else nb["cells"][:upto + 1]
    bad = [f"cell {i + 1} did not run" for i, cell in enumerate(cells)
           if cell["cell_type"] == "code" and cell["source"] and not cell.get("execution_count")]
    for i, cell in enumerate(cells):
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


def slider_changes_picture(page: Page, name: str, label: str, key: str, presses: int) -> None:
    """In the widget that has a slider called ``label``: ``presses`` of ``key`` on that slider's handle must
    redraw the widget's plot."""
    sliders = [f".widget-slider:has-text('{label}')", f".widget-hslider:has-text('{label}')"]
    widget = page.locator(", ".join(f".widget-vbox:has({x})" for x in sliders)).first
    widget.scroll_into_view_if_needed()
    image = widget.locator(".jp-OutputArea-output img").first
    image.wait_for(timeout=60_000)
    before = image.get_attribute("src") or ""
    handle = widget.locator(", ".join(f"{x} .noUi-handle" for x in sliders)).first
    handle.click()
    for _ in range(presses):
        handle.press(key)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if (image.get_attribute("src") or "") != before:
            return
        page.wait_for_timeout(300)
    raise AssertionError(f"{name}: the plot did not change after moving the {label} slider")


def drive_boltzmann_explorer(page: Page) -> None:
    """08's explorer: the alpha slider redraws the Boltzmann target and its best squashed Gaussian."""
    slider_changes_picture(page, "08_sac", "alpha", "ArrowRight", 10)  # 10 steps of 0.05 in log10: 0.3 -> ~0.95


def drive_gae_explorer(page: Page) -> None:
    """09's explorer: the lambda slider and the gamma slider each redraw the advantages and the weights."""
    slider_changes_picture(page, "09_a2c_gae", "lambda", "ArrowLeft", 20)  # 0.95 -> 0.75
    slider_changes_picture(page, "09_a2c_gae", "gamma", "ArrowLeft", 10)  # 0.99 -> 0.94


WIDGETS = {"01_mdp": drive_value_iteration_explorer, "08_sac": drive_boltzmann_explorer,
           "09_a2c_gae": drive_gae_explorer}
WIDGET_CELLS = {"08_sac": "boltzmann_explorer(", "09_a2c_gae": "gae_explorer("}  # for --to-widget


# A cohort of three for notebook 01: bob's policy_evaluation is ann's, renamed and commented; cat's is her own.
COHORT = {
    "ann": """def policy_evaluation(mdp, policy, tol=1e-10):
    V = np.zeros(mdp.n_states)
    while True:
        Q = mdp.R + mdp.gamma * mdp.P @ np.where(mdp.terminal, 0.0, V)
        V_new = np.where(mdp.terminal, 0.0, (policy * Q).sum(axis=1))
        if np.abs(V_new - V).max() < tol:
            return V_new
        V = V_new
""",
    "bob": """def policy_evaluation(mdp, policy, tol=1e-10):
    values = np.zeros(mdp.n_states)  # start from zero
    while True:
        # one sweep of the Bellman expectation backup
        q = mdp.R + mdp.gamma * mdp.P @ np.where(mdp.terminal, 0.0, values)
        updated = np.where(mdp.terminal, 0.0, (policy * q).sum(axis=1))
        if np.abs(updated - values).max() < tol:  # converged
            return updated
        values = updated
""",
    "cat": """def policy_evaluation(mdp, policy, tol=1e-10):
    P_pi = np.einsum("sa,sat->st", policy, mdp.P) * ~mdp.terminal[None, :]
    r_pi = np.einsum("sa,sa->s", policy, mdp.R)
    V = np.linalg.solve(np.eye(mdp.n_states) - mdp.gamma * P_pi, r_pi)
    return np.where(mdp.terminal, 0.0, V)
""",
}


def similarity_report(browser) -> list[str]:
    """`grader similarity` on COHORT, as an instructor runs it; its page opened from file://; the
    flagged pair (ann ~ bob) must be shown side by side, matching lines highlighted in both panes."""
    root = OUT / "similarity"
    (root / "cohort").mkdir(parents=True)
    for student, source in COHORT.items():
        (root / "cohort" / f"01_mdp-{student}.py").write_text("import numpy as np\n\n" + source)
    subprocess.run([str(Path(sys.executable).parent / "grader"), "similarity", str(root / "cohort"), "--out",
                    str(root / "report")], check=True, stdout=subprocess.DEVNULL)
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    page.goto((root / "report" / "similarity.html").as_uri())
    pair = page.locator(".pair").first
    pair.scroll_into_view_if_needed()
    panes = pair.locator(".pane")
    failures = []
    if panes.count() != 2:
        return [f"similarity report: {panes.count()} code panes in the first pair, expected 2"]
    left, right = panes.nth(0).bounding_box(), panes.nth(1).bounding_box()
    if not (left and right and abs(left["y"] - right["y"]) < 2 and left["x"] + left["width"] <= right["x"]):
        failures.append(f"similarity report: the two panes are not side by side ({left}, {right})")
    for i in range(2):
        if not panes.nth(i).locator(".match").first.is_visible():
            failures.append(f"similarity report: no matching line highlighted in pane {i + 1}")
    titles = " ".join(panes.nth(i).locator("h4").inner_text() for i in range(2))
    if not ("ann" in titles and "bob" in titles):
        failures.append(f"similarity report: the first pair is not ann ~ bob ({titles})")
    page.screenshot(path=str(OUT / "similarity.png"), full_page=False)
    page.close()
    return failures


def main(only: list[str], to_widget: list[str], similarity: bool = False, math: bool = False) -> int:
    start = time.monotonic()
    shutil.rmtree(OUT, ignore_errors=True)
    OUT.mkdir(parents=True)
    if similarity and not (only or to_widget or math):  # the report alone: no JupyterLab needed
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            failures = similarity_report(browser)
            browser.close()
        print(f"similarity report: {time.monotonic() - start:.0f} s, screenshot {OUT / 'similarity.png'}")
        for f in failures:
            print("FAIL", f)
        return 1 if failures else 0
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
            if math:  # every notebook's formulas, before any runs (the markdown is all there on opening)
                tick = time.monotonic()
                for path in sorted(nbs.glob("[0-9][0-9]_*.ipynb")):
                    url = f"http://127.0.0.1:{port}/lab/tree/{path.name}?reset&token={token}"
                    failures += [f"{path.stem}: MathJax cannot typeset {e!r}" for e in math_errors(page, url)]
                    for kernel in page.request.get(f"{api}?token={token}").json():
                        page.request.delete(f"{api}/{kernel['id']}?token={token}")
                print(f"formulas of every notebook typeset: {time.monotonic() - tick:.0f} s")
            for path in sorted(nbs.glob("[0-9][0-9]_*.ipynb")):
                if (only or to_widget or math) and path.stem not in only + to_widget:
                    continue
                tick = time.monotonic()
                url = f"http://127.0.0.1:{port}/lab/tree/{path.name}?reset&token={token}"  # ?reset: only this one open
                try:
                    if path.stem in to_widget:
                        upto = run_to_widget(page, url, path, WIDGET_CELLS[path.stem])
                        failures += [f"{path.stem}, {e}" for e in errors_in(path, upto)]
                    else:
                        run_all(page, url, path.stem)
                        failures += [f"{path.stem}, {e}" for e in errors_in(path)]
                    if path.stem in WIDGETS:
                        WIDGETS[path.stem](page)
                except Exception as exc:  # noqa: BLE001 -- report every notebook, then fail
                    failures.append(f"{path.stem}: {type(exc).__name__}: {exc}".splitlines()[0])
                page.screenshot(path=str(OUT / f"{path.stem}.png"), full_page=False)
                how = "to its widget" if path.stem in to_widget else "Run All"
                print(f"{path.stem} ({how}): {time.monotonic() - tick:.0f} s, screenshot {OUT / (path.stem + '.png')}")
                for kernel in page.request.get(f"{api}?token={token}").json():  # free the CPU for the next one
                    page.request.delete(f"{api}/{kernel['id']}?token={token}")
            if similarity:
                tick = time.monotonic()
                failures += similarity_report(browser)
                print(f"similarity report: {time.monotonic() - tick:.0f} s, screenshot {OUT / 'similarity.png'}")
            browser.close()
    finally:
        lab.terminate()
        lab.wait(timeout=30)
    print(f"browser test wall time: {time.monotonic() - start:.0f} s")
    for f in failures:
        print("FAIL", f)
    return 1 if failures else 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("only", nargs="*", metavar="NOTEBOOK", help="Run All in these (default: every notebook)")
    parser.add_argument("--to-widget", nargs="+", default=[], choices=sorted(WIDGET_CELLS), metavar="NOTEBOOK",
                        help=f"run these only up to their widget, and drive it ({', '.join(sorted(WIDGET_CELLS))})")
    parser.add_argument("--similarity-report", action="store_true",
                        help="also (alone: only) open `grader similarity`'s HTML report of a cohort of three")
    parser.add_argument("--math", action="store_true",
                        help="first open every notebook and fail on any formula MathJax cannot typeset")
    args = parser.parse_args()
    sys.exit(main(args.only, args.to_widget, args.similarity_report, args.math))
