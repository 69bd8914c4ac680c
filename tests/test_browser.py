"""The real lab in a real browser: `rlcourse lab`, Debian's chromium, Playwright.

A student's first steps, in a temporary copy of the course (a git repository of its own):
open 00_start_here from the printed link, run all its cells (no error, figures rendered),
open their copy of exercise 01 from the file browser, type a wrong `epsilon_greedy`, run
its check and see the feedback. Afterwards `git status` in the copy is clean: running the
course's notebooks never changes them, and the student's work lives in the ignored my-work/.

Then every unit's exploration, in one notebook of their own (each lecture's first code cell,
the imports, and its cells tagged ``exploration``; tests/test_lecture_text.py keeps them
runnable that way): each control moved as a student moves it redraws the figure below it.

Needs /usr/bin/chromium (Debian: apt-get install chromium; .ci/run installs it) and the
`playwright` package (the dev extra); no browser is downloaded.
"""

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow     # JupyterLab in a real browser: not in the fast tier

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
WRONG_EPSILON_GREEDY = (  # explores with probability 1 - epsilon: the classic slip
    "def epsilon_greedy(Q, epsilon, rng):\n"
    "    if rng.random() < 1 - epsilon:\n"
    "        return int(rng.integers(len(Q)))\n"
    "    return int(np.argmax(Q))\n")

if not Path(CHROMIUM).exists():
    pytest.skip(f"no {CHROMIUM}: install Debian's chromium (apt-get install chromium), "
                "as .ci/run does", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="playwright is not installed: pip install -e \".[dev]\"")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def git(*args, cwd):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture(scope="module")
def tmp_module(tmp_path_factory):
    return tmp_path_factory.mktemp("browser")


@pytest.fixture(scope="module")
def course(tmp_module):
    """A copy of the course's notebooks in a git repository of its own."""
    copy = tmp_module / "course"
    for folder in ("notebooks", "exercises", "solutions"):
        shutil.copytree(ROOT / folder, copy / folder,
                        ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    shutil.copy(ROOT / ".gitignore", copy / ".gitignore")
    git("init", "-q", cwd=copy)
    git("add", ".", cwd=copy)
    git("-c", "user.name=test", "-c", "user.email=test@example.org", "commit", "-q", "-m",
        "course", cwd=copy)
    return copy


@pytest.fixture(scope="module")
def lab(course, tmp_module):
    """`rlcourse lab` on a free port in the copy; yields its printed link; stops it after."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("CI", "DISPLAY", "WAYLAND_DISPLAY")}
    env["JUPYTER_RUNTIME_DIR"] = str(tmp_module / "runtime")
    env["JUPYTERLAB_WORKSPACES_DIR"] = str(tmp_module / "workspaces")
    env["JUPYTERLAB_SETTINGS_DIR"] = str(tmp_module / "settings")
    process = subprocess.Popen(
        [sys.executable, "-m", "rlcourse_machinery.cli", "lab", "--port", str(port),
         "--ServerApp.port_retries=0", "--LabApp.expose_app_in_browser=True"],
        cwd=course, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    lines = []
    threading.Thread(target=lambda: lines.extend(process.stdout), daemon=True).start()
    try:
        deadline = time.monotonic() + 120
        while not any("/lab/tree/" in line for line in lines):
            assert process.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.2)
        LAB_LOG[:] = [lines]                    # for the failure messages below
        yield next(line.strip() for line in lines if "/lab/tree/" in line)
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            raise


LAB_LOG = []   # the running lab's output lines (the `lab` fixture fills it)


def lab_log_tail(n=25):
    return "".join(LAB_LOG[0][-n:]) if LAB_LOG else "(no lab output)"


def wait_until_run(page, timeout_ms):
    """Wait until every code cell of the current notebook has run (no [*], no [ ]), or a cell
    has failed (JupyterLab then leaves the cells after it unrun): the caller's check of the
    error outputs says which."""
    try:
        page.wait_for_function("""() => {
            const prompts = [...document.querySelectorAll(
                '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-CodeCell .jp-InputPrompt')];
            const failed = document.querySelector(
                '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"] .ansi-red-fg, '
                + '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-RenderedText[data-mime-type="application/vnd.jupyter.error"]');
            return failed !== null || (prompts.length > 0
                && prompts.every(p => /\\[\\d+\\]/.test(p.textContent)));
        }""", timeout=timeout_ms)
    except sync_api.TimeoutError:
        prompts = page.evaluate("""() => [...document.querySelectorAll(
            '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-CodeCell .jp-InputPrompt')]
            .map(p => p.textContent.trim())""")
        status = page.evaluate("""() => {
            const context = window.jupyterapp.shell.currentWidget.sessionContext;
            const kernel = context.session && context.session.kernel;
            return [context.kernelDisplayStatus, kernel && kernel.connectionStatus,
                    [...document.querySelectorAll('.jp-Dialog')].map(d => d.innerText)];
        }""")
        raise AssertionError(f"cells not run after {timeout_ms / 1000:.0f} s; prompts: {prompts}; "
                             f"errors: {page.evaluate(ERRORS)}; kernel status, connection, "
                             f"dialogs: {status}; the lab's last output:\n{lab_log_tail()}"
                             ) from None


KERNEL_READY = """() => {
    const context = window.jupyterapp.shell.currentWidget.sessionContext;
    const kernel = context.session && context.session.kernel;
    return Boolean(kernel) && kernel.connectionStatus === 'connected'
        && context.kernelDisplayStatus === 'idle';
}"""


def wait_for_kernel(page, seconds=180.0):
    """Wait until the notebook's kernel is connected and idle. JupyterLab sometimes asks
    "Select Kernel" while it is still starting one: answer as a student would, with the
    preselected Python 3 (ipykernel)."""
    deadline = time.monotonic() + seconds
    while not page.evaluate(KERNEL_READY):
        dialog = page.locator(".jp-Dialog", has_text="Select Kernel")
        if dialog.count():
            dialog.get_by_role("button", name="Select", exact=True).click()
        assert time.monotonic() < deadline, (
            f"no idle kernel after {seconds:.0f} s; the lab's last output:\n{lab_log_tail()}")
        page.wait_for_timeout(250)


def dismiss_dialogs(page, seconds=5.0):
    """Close any modal dialog (Escape), waiting a little for one that is still opening."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if page.locator(".jp-Dialog").count():
            page.keyboard.press("Escape")
        page.wait_for_timeout(250)
    dialogs = page.locator(".jp-Dialog")
    if dialogs.count():
        raise AssertionError("a dialog stays open: " + dialogs.first.inner_text()[:300])


ERRORS = """() => {
    const notebook = window.jupyterapp.shell.currentWidget.content.model;
    const errors = [];
    for (let i = 0; i < notebook.cells.length; i++) {
        const cell = notebook.cells.get(i);
        if (cell.type !== 'code') continue;
        for (const output of cell.outputs.toJSON())
            if (output.output_type === 'error') errors.push(output.ename + ': ' + output.evalue);
    }
    return errors;
}"""


def test_a_student_runs_the_first_notebook_and_checks_an_exercise(course, lab, tmp_path):
    with sync_api.sync_playwright() as playwright:
        browser = launch(playwright, tmp_path)
        try:
            # the link rlcourse lab printed opens the first notebook
            page = open_and_run_all(browser, lab, "00_start_here.ipynb")
            figures = page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-RenderedImage img")
            figures.first.wait_for()
            assert page.evaluate("img => img.naturalWidth", figures.first.element_handle()) > 0

            # saving is refused (autosave too): running a lecture never changes the checkout
            page.keyboard.press("ControlOrMeta+s")
            page.get_by_text("is read-only").first.wait_for()
            dismiss_dialogs(page)  # a read-only save may also open a dialog, which would
            # swallow the clicks below

            # the student's copy of exercise 01, through the file browser
            if not page.locator(".jp-FileBrowser").is_visible():
                page.locator(".jp-SideBar.jp-mod-left .lm-TabBar-tab[data-id='filebrowser']").click()
            page.locator(".jp-FileBrowser .jp-BreadCrumbs-home").click()
            page.locator(".jp-DirListing-item", has_text="my-work").first.dblclick()
            page.locator(".jp-DirListing-item", has_text="01_bandits_exercise.ipynb").first.dblclick()
            page.locator(".lm-TabBar-tab", has_text="01_bandits_exercise.ipynb").wait_for()
            wait_for_kernel(page)
            cells = page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook-cell")
            blank = cells.filter(has_text="def epsilon_greedy").first
            blank.locator(".cm-content").click()
            page.keyboard.press("ControlOrMeta+a")
            page.keyboard.press("Delete")
            page.keyboard.insert_text(WRONG_EPSILON_GREEDY)
            check_cell = cells.filter(has_text='check("01.epsilon_greedy"').first
            check_cell.locator(".jp-InputPrompt").click()
            page.get_by_role("menuitem", name="Run", exact=True).click()
            page.get_by_role("menuitem", name="Run All Above Selected Cell").click()
            page.wait_for_function("""() => [...document.querySelectorAll(
                '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-InputPrompt')].some(
                p => /\\[2\\]/.test(p.textContent))""")
            check_cell.locator(".jp-InputPrompt").click()
            page.keyboard.press("Control+Enter")
            feedback = check_cell.locator(".jp-OutputArea-output", has_text="01.epsilon_greedy")
            feedback.wait_for()
            assert "failed" in feedback.inner_text()
            assert "NotImplementedError" not in feedback.inner_text()
            page.keyboard.press("ControlOrMeta+s")  # the student's copy saves
            saved = course / "my-work" / "01_bandits_exercise.ipynb"
            deadline = time.monotonic() + 60
            while "rng.random() < 1 - epsilon" not in saved.read_text():
                assert time.monotonic() < deadline, "the student's copy was not saved"
                time.sleep(0.5)
        finally:
            browser.close()
    # the lecture ran and the exercise was edited, yet the course's files are untouched
    assert git("status", "--porcelain", cwd=course) == ""


def open_and_run_all(browser, url, name):
    """A new page on `url`, the notebook `name` open in it, its kernel idle, every cell run
    without an error; returns the page."""
    page = browser.new_page()
    page.set_default_timeout(180_000)  # generous: CI runs notebooks alongside
    page.goto(url)
    page.locator(".lm-TabBar-tab", has_text=name).wait_for()
    # the shared lab may also restore the other test's notebooks, in hidden panels
    page.locator(".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook-cell").first.wait_for()
    wait_for_kernel(page)
    page.get_by_role("menuitem", name="Run", exact=True).click()
    page.get_by_role("menuitem", name="Run All Cells", exact=True).click()
    wait_until_run(page, 300_000)
    assert page.evaluate(ERRORS) == []
    return page


def launch(playwright, tmp_path):
    return playwright.chromium.launch_persistent_context(
        str(tmp_path / "chromium-profile"), executable_path=CHROMIUM, headless=True,
        args=FLAGS, viewport={"width": 1400, "height": 1000})


def explorations_notebook(lectures):
    """Each lecture's first code cell (its imports) and its cells tagged `exploration`,
    outputs cleared, in one notebook; the cells' ids say which unit each is from."""
    import nbformat
    from nbformat.v4 import new_markdown_cell, new_notebook

    cells = []
    for path in lectures:
        notebook = nbformat.read(path, as_version=4)
        code = [cell for cell in notebook.cells if cell.cell_type == "code"]
        chosen = [code[0]] + [cell for cell in code[1:]
                              if "exploration" in cell.metadata.get("tags", [])]
        cells.append(new_markdown_cell(f"## {path.stem}"))
        for number, cell in enumerate(chosen):
            cell = nbformat.from_dict(dict(cell, outputs=[], execution_count=None,
                                           id=f"{path.stem[:2]}-{number}"))
            cell.metadata = {"tags": ["exploration"]} if number else {}
            cells.append(cell)
    return new_notebook(cells=cells, metadata=notebook.metadata)


EXPLORATION_CELLS = """() => {
    const cells = window.jupyterapp.shell.currentWidget.content.model.cells;
    const found = [];
    for (let i = 0; i < cells.length; i++) {
        const tags = cells.get(i).getMetadata('tags') || [];
        if (tags.includes('exploration')) found.push(i);
    }
    return found;
}"""

CELL_ID = """index => window.jupyterapp.shell.currentWidget.content.model.cells.get(index).id"""

SHOW_CELL = """index => {
    // scrolled into view, so that the windowed notebook renders it and its outputs
    const notebook = window.jupyterapp.shell.currentWidget.content;
    notebook.activeCellIndex = index;
    notebook.scrollToItem(index, 'center');
    return notebook.widgets[index].node;
}"""

MOVE_A_CONTROL = """cell => {
    // the exploration's first control, moved as a student would: the next value
    const root = cell.querySelector('.jp-OutputArea');
    const slider = root.querySelector('.widget-slider .noUi-handle');
    if (slider) {      // one step up, or down from the top of its range
        slider.focus();
        const atTop = slider.getAttribute('aria-valuenow') === slider.getAttribute('aria-valuemax');
        return atTop ? 'ArrowLeft' : 'ArrowRight';
    }
    const toggle = root.querySelector('.widget-toggle-button:not(.mod-active)');
    if (toggle) { toggle.click(); return 'toggle'; }
    const select = root.querySelector('.widget-dropdown select');
    if (select) {
        select.selectedIndex = (select.selectedIndex + 1) % select.options.length;
        select.dispatchEvent(new Event('change', {bubbles: true}));
        return 'dropdown';
    }
    const box = root.querySelector('.widget-checkbox input');
    if (box) { box.click(); return 'checkbox'; }
    return null;
}"""

FIGURE = """cell => {
    const img = cell.querySelector('.jp-OutputArea .jp-RenderedImage img');
    return img ? img.src : null;
}"""


def test_every_units_exploration_redraws_when_its_control_moves(course, lab, tmp_path):
    import nbformat

    lectures = sorted((course / "notebooks").glob("*.ipynb"))
    (course / "my-work").mkdir(exist_ok=True)
    nbformat.write(explorations_notebook(lectures), course / "my-work" / "explorations.ipynb")
    with sync_api.sync_playwright() as playwright:
        browser = launch(playwright, tmp_path)
        try:
            page = open_and_run_all(browser, lab.replace("notebooks/00_start_here.ipynb",
                                                         "my-work/explorations.ipynb"),
                                    "explorations.ipynb")
            indices = page.evaluate(EXPLORATION_CELLS)
            assert len(indices) >= len(lectures), indices     # one at least per unit
            for index in indices:
                handle = page.evaluate_handle(SHOW_CELL, index)
                page.wait_for_function(FIGURE, arg=handle)
                before = page.evaluate(FIGURE, handle)
                kind = page.evaluate(MOVE_A_CONTROL, handle)
                assert kind, f"exploration cell {index} shows no control"
                if kind.startswith("Arrow"):         # a slider, moved by its keyboard step
                    page.keyboard.press(kind)
                try:
                    page.wait_for_function(f"([cell, before]) => ({FIGURE})(cell) !== before",
                                           arg=[handle, before], timeout=60_000)
                except sync_api.TimeoutError:
                    unit = page.evaluate(CELL_ID, index)
                    raise AssertionError(f"exploration {unit} (cell {index}): moving its {kind} "
                                         "did not redraw the figure within 60 s; errors: "
                                         f"{page.evaluate(ERRORS)}") from None
                assert page.evaluate(ERRORS) == [], f"after moving cell {index}'s {kind}"
        finally:
            browser.close()
