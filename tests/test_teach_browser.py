"""End to end: ``aara teach`` on the simulated iCub, driven from a real headless Chromium.

Needs Debian's ``chromium`` (``.ci/run`` installs it) and Playwright for Python (the
``test`` extra); Playwright's own browser download is not used.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from aara.teach.screenshot import CHROMIUM, TeachServer, eye_t, open_browser, wait_for

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not Path(CHROMIUM).exists(),
        reason=f"needs Debian's chromium at {CHROMIUM} (apt-get install chromium)",
    ),
]
pytest.importorskip("playwright.sync_api", reason="needs Playwright for Python")


def test_teach_in_the_browser(tmp_path: Path) -> None:
    run = tmp_path / "run"
    with TeachServer(run, world="mujoco") as server, open_browser() as browser:
        page = browser.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(server.url)
        page.wait_for_selector("#conn.on", timeout=30_000)

        # the camera image updates
        wait_for(lambda: eye_t(page) >= 0, 30, "the first eye image")
        first = eye_t(page)
        wait_for(lambda: eye_t(page) >= first + 3, 30, "the eye image to update")
        frames = int(page.get_attribute("#eye", "data-frames"))
        assert frames >= 2
        assert page.get_attribute("#scene", "src").startswith("data:image/jpeg;base64,")

        # "bad" for the arm until the arm's state changes on the page
        page.wait_for_selector("#arm-state")
        before = page.text_content("#arm-state")
        assert before in ("POS1", "POS2", "POS5", "POS6")
        changed = None
        for _ in range(20):
            page.click("#btn-arm-bad")
            try:
                changed = wait_for(
                    lambda: (
                        (page.text_content("#arm-state") or before) != before
                        and page.text_content("#arm-state")
                    ),
                    3,
                    "the arm to react",
                )
                break
            except TimeoutError:
                continue
        assert changed and changed != before, "the arm never changed its state"
        assert page.locator("#nps li").count() >= 1
        assert "person" in page.text_content("#nps")

        # the keyboard shortcut shown on the button does the same
        assert page.text_content("#btn-hand-bad kbd") == "S"
        page.keyboard.press("s")
        wait_for(lambda: "hand" in (page.text_content("#nps") or ""), 10, "the hand's NP")

        # save and load by name, in the run's models folder; never over a model unless
        # "replace" is ticked; a path is refused by the page and by the server
        def status() -> str:
            return page.text_content("#status") or ""

        page.fill("#model-name", "mine")
        page.click("#btn-save")
        wait_for(lambda: status().startswith("✓ save"), 10, "the save's reply")
        assert (run / "models" / "mine.npz").exists()
        page.click("#btn-save")
        wait_for(lambda: "exists already" in status(), 10, "the refusal to overwrite")
        page.check("#model-overwrite")
        page.click("#btn-save")
        wait_for(lambda: status().startswith("✓ save"), 10, "the save over it")
        page.uncheck("#model-overwrite")
        page.click("#btn-load")
        wait_for(lambda: status().startswith("✓ load"), 10, "the load's reply")
        page.fill("#model-name", "../../outside.npz")
        page.click("#btn-save")
        wait_for(lambda: "not a path" in status(), 10, "the page's refusal of a path")
        page.evaluate('send({cmd: "save", name: "../outside.npz"})')  # past the page's check
        wait_for(lambda: "plain file name" in status(), 10, "the server's refusal")
        assert not (tmp_path / "outside.npz").exists() and not (run / "outside.npz").exists()
        page.click("#saved li")
        assert page.input_value("#model-name") == "mine.npz"

        # nothing sticks out of its panel (the ball buttons, the learner's list)
        spill = page.evaluate(
            """() => [...document.querySelectorAll('section.panel')].flatMap(panel => {
                const right = panel.getBoundingClientRect().right + 1;
                return [...panel.querySelectorAll('button, select, input, label')]
                    .filter(el => el.getBoundingClientRect().right > right)
                    .map(el => el.id || el.textContent.trim());
            })"""
        )
        assert not spill, f"out of their panel: {spill}"

        shot = tmp_path / "teach.png"
        page.screenshot(path=str(shot), full_page=True)
        assert shot.stat().st_size > 50_000
        if os.environ.get("AARA_TEACH_SCREENSHOT"):
            shutil.copy(shot, os.environ["AARA_TEACH_SCREENSHOT"])

        # a second viewer, then the first tab closed: the run goes on
        other = browser.new_page()
        other.goto(server.url)
        page.close()
        t = eye_t(other) if eye_t(other) >= 0 else 0
        wait_for(lambda: eye_t(other) > t + 3, 30, "the run to go on in the other tab")
        assert not errors, errors
    assert server.returncode == 0, "\n".join(server.output)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["totals"]["np_person"] >= 2
    assert (run / "model.npz").exists()
    from aara.experiment.figures import figure5

    figure5(run, run / "figure5.png")
