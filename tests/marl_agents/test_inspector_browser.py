"""``marl-inspect`` in a real browser: headless Chromium (Debian's ``chromium`` and ``chromium-driver``, which
``.ci/run`` installs) opens the page of a trained run, reads the Q-map panel's greedy pixel, clicks the action map to
act (a left and a right click), and opens a second page beside the first.

Set ``MARL_INSPECT_SCREENSHOT=docs/screenshots/inspector.png`` to refresh the documentation's screenshot.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("starlette", reason="marl-inspect needs the [inspect] extra (starlette, uvicorn)")
webdriver = pytest.importorskip("selenium.webdriver", reason="the browser test drives Chromium with selenium")

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    not (CHROMIUM and DRIVER),
    reason="no chromium / chromedriver on PATH (apt-get install -y chromium chromium-driver; .ci/run installs them)",
)
SEED = 1_000_000  # marl-eval's first test episode
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,1500")  # fmt: skip
TIMEOUT = 120  # seconds for the page to reflect a step (a busy 2-core machine renders slowly)


@pytest.fixture
def browser(monkeypatch, tmp_path):
    from selenium.webdriver.chrome.service import Service

    monkeypatch.setenv("SE_OFFLINE", "true")  # Selenium Manager downloads nothing: the driver is Debian's
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*FLAGS, f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}"):
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options, service=Service(DRIVER))
    driver.set_page_load_timeout(TIMEOUT)
    yield driver
    driver.quit()


def _state(url: str, sid: str) -> dict:
    with urllib.request.urlopen(f"{url}api/sessions/{sid}/state", timeout=60) as response:
        return json.loads(response.read())


def _greedy_of_the_loaded_policy(run: Path) -> tuple[int, int, int]:
    from marl_agents.evaluate import load_policy
    from marl_agents.trainer import make_env
    from sim_env.actions import unravel_action

    config, policy, _ = load_policy(run)
    env = make_env(config)
    observations, infos = env.reset(seed=SEED)
    agent = env.agents[0]
    action = policy.learner(agent).greedy_action(policy.acting_state(agent, observations[agent], infos[agent],
                                                                     ground_truth=False))  # fmt: skip
    env.close()
    return unravel_action(action)


def test_the_page_shows_the_greedy_pixel_and_a_click_on_the_map_is_the_agent_s_action(tiny_run, browser, tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    from marl_agents.inspector import server

    expected = _greedy_of_the_loaded_policy(tiny_run)
    wait = WebDriverWait(browser, TIMEOUT)
    with server.start(tiny_run, seed=SEED, port=0) as running:
        browser.get(running.url)
        wait.until(lambda d: d.find_element(By.ID, "greedy").get_attribute("data-row") is not None)
        greedy = browser.find_element(By.ID, "greedy")
        shown = tuple(int(greedy.get_attribute(f"data-{k}")) for k in ("channel", "row", "col"))
        assert shown == expected, greedy.text
        assert f"row {expected[1]}, col {expected[2]}" in greedy.text
        assert browser.find_element(By.ID, "decisions").text == "0"
        sid = browser.find_element(By.TAG_NAME, "body").get_attribute("data-session")
        agent = _state(running.url, sid)["ready"]

        # A left click with "move" chosen: pixel (row 30, col 60) of the 384 px map (4 screen px per map px).
        action_map = browser.find_element(By.ID, "action-map")
        wait.until(lambda d: d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", action_map))
        size = action_map.size
        assert (size["width"], size["height"]) == (384, 384)

        def at(row: int, col: int) -> ActionChains:  # offsets from the element's centre
            return ActionChains(browser).move_to_element_with_offset(action_map, col * 4 + 2 - 192, row * 4 + 2 - 192)

        at(30, 60).click().perform()
        wait.until(lambda d: d.find_element(By.ID, "decisions").text == "1")
        after = next(a for a in _state(running.url, sid)["agents"] if a["name"] == agent)
        taken = after["last_action"]
        assert (taken["channel"], taken["row"], taken["col"]) == (0, 30, 60)
        assert after["last_action"]["by"] == "you" and after["yours"]
        row = browser.find_element(By.ID, f"agent-{agent}").text
        assert "move at row 30, col 60 (by you)" in row and " you " in f" {row} "
        assert browser.find_element(By.ID, "yours").is_selected()  # the clicked agent is now steered by hand

        # A right click is the second channel (move, then rescue) wherever the radio button stands.
        wait.until(lambda d: _state(running.url, sid)["ready"] == agent)
        at(70, 20).context_click().perform()
        wait.until(lambda d: d.find_element(By.ID, "decisions").text == "2")
        taken = next(a for a in _state(running.url, sid)["agents"] if a["name"] == agent)["last_action"]
        assert (taken["channel"], taken["row"], taken["col"]) == (1, 70, 20)
        assert "move, then rescue at row 70, col 20" in browser.find_element(By.ID, f"agent-{agent}").text
        wait.until(lambda d: d.execute_script(
            "return [...document.images].every((i) => i.complete && i.naturalWidth > 0)"))  # fmt: skip
        shot = tmp_path / "inspector.png"
        browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
        if os.environ.get("MARL_INSPECT_SCREENSHOT"):
            target = Path(os.environ["MARL_INSPECT_SCREENSHOT"])
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(shot, target)

        # A second page beside the first: its own session and env, at the start of its own episode.
        first = browser.current_window_handle
        browser.switch_to.new_window("tab")
        browser.get(running.url)
        wait.until(lambda d: d.find_element(By.TAG_NAME, "body").get_attribute("data-session"))
        other = browser.find_element(By.TAG_NAME, "body").get_attribute("data-session")
        assert other != sid and browser.find_element(By.ID, "decisions").text == "0"
        browser.find_element(By.ID, "step").click()
        wait.until(lambda d: d.find_element(By.ID, "decisions").text == "1")
        browser.switch_to.window(first)
        assert browser.find_element(By.ID, "decisions").text == "2" and _state(running.url, sid)["decisions"] == 2
