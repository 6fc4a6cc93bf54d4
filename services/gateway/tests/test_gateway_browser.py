"""The page at / in headless Chromium (Debian's chromium + chromedriver) against a real cerebellum and sim."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable, Iterator
from itertools import pairwise
from typing import Any

import httpx
import pytest
from gateway_testutil import ALERTS_AUTH, BRAIN_PATH, Gateway, Robot, StandinBrain, alertmanager_note

from cerebra.common.arm import ARM

CHROMIUM, CHROMEDRIVER = shutil.which("chromium") or "/usr/bin/chromium", shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (shutil.which("chromium") and CHROMEDRIVER),
                                reason="needs Debian's chromium and chromedriver")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="cerebra-chromium-")
    opts = Options()
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-dev-shm-usage", "--window-size=1280,1000", f"--user-data-dir={profile}"):
        opts.add_argument(flag)
    opts.binary_location = CHROMIUM
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def test_page_shows_camera_lidar_status_and_sends_instructions(open_gateway: Gateway, browser: Any) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    g = open_gateway
    httpx.post(f"{g.url}/stop", timeout=10)
    d = browser
    d.get(g.url + "/")
    wait = WebDriverWait(d, 30, poll_frequency=0.2)
    js = d.execute_script

    # a camera frame arrives (MJPEG decoded into the <img>) at the sim's resolution
    wait.until(lambda _: js("return document.getElementById('camera').naturalWidth") > 0)
    assert js("return document.getElementById('camera').naturalWidth") == 320
    # the status stream is live and the robot is stopped
    wait.until(lambda _: d.find_element(By.ID, "conn").text == "live")
    wait.until(lambda _: d.find_element(By.ID, "st-source").text == "STOP")
    # the lidar plot drew scan points (some non-background pixels in blue)
    wait.until(lambda _: js("""
        const c = document.getElementById('lidar'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i + 2] > 200 && d[i] < 120) n++;
        return n > 50;"""))

    # the mobile base's page: camera and lidar, none of the arm's cards
    assert js("return document.body.dataset.robot") == "mobile_base"
    assert d.find_element(By.ID, "lidar").is_displayed()
    assert not d.find_element(By.ID, "arm-card").is_displayed()
    assert not d.find_element(By.ID, "arm-cams-card").is_displayed()

    # this robot has no brain, so no brain map: its card stays hidden once the page has asked twice
    wait.until(lambda _: js("return brainView.polls") >= 2)
    assert not d.find_element(By.ID, "brain-card").is_displayed()

    # no lidar reading in a sector (the cerebellum leaves it unset: JSON null) reads "—", not "-1.00 m";
    # brain outcomes show every count and mark the failures
    shown = js("""
        renderStatus(Object.assign({}, state.status, {
            lidar: {front_min_m: null, left_min_m: 1.25, right_min_m: null, global_min_m: 1.25, obstacle_front: false},
            brain_outcomes: {ok: 12, timeout: 3, http_502: 1, stale: 0}}));
        return [document.getElementById('st-lidar').textContent, document.getElementById('st-brain-outcomes').textContent,
                [...document.querySelectorAll('#st-brain-outcomes .failed')].map(e => e.textContent)];""")
    assert shown[0] == "front — · left 1.25 m · right —", shown
    assert shown[1] == "ok 12 · timeout 3 · http 502 1" and shown[2] == ["timeout 3", "http 502 1"], shown

    # type an instruction into the box and send it
    box = d.find_element(By.ID, "instruction-text")
    box.send_keys("explore the arena")
    d.find_element(By.ID, "send").click()
    wait.until(lambda _: d.find_element(By.ID, "st-instruction").text == "explore the arena")
    wait.until(lambda _: d.find_element(By.ID, "st-source").text in ("FALLBACK", "HARD AVOID", "SAFETY SLOWDOWN"))
    assert "sent" in d.find_element(By.ID, "result").text
    assert httpx.get(f"{g.url}/status", timeout=10).json()["instruction"] == "explore the arena"

    # the big stop button stops the robot
    d.find_element(By.ID, "stop").click()
    wait.until(lambda _: d.find_element(By.ID, "st-source").text == "STOP")
    assert "robot stopped" in d.find_element(By.ID, "st-instruction").text
    assert httpx.get(f"{g.url}/status", timeout=10).json()["instruction"] is None

    # the task row: state, text and elapsed time while it runs, a cancel button that ends it
    assert httpx.post(f"{g.url}/instruction", json={"text": "turn left", "id": "page-task"}, timeout=10).status_code == 202
    wait.until(lambda _: d.find_element(By.ID, "task-state").text == "running")
    assert '"turn left" (id page-task)' in d.find_element(By.ID, "task-text").text
    wait.until(lambda _: d.find_element(By.ID, "task-elapsed").text not in ("", "0.0 s of 300 s"))
    assert " s of 300 s" in d.find_element(By.ID, "task-elapsed").text
    d.find_element(By.ID, "task-cancel").click()
    wait.until(lambda _: d.find_element(By.ID, "task-state").text == "cancelled")
    assert "stopped" in d.find_element(By.ID, "task-reason").text
    assert not d.find_element(By.ID, "task-cancel").is_displayed()
    wait.until(lambda _: d.find_element(By.ID, "st-source").text == "STOP")
    assert httpx.get(f"{g.url}/tasks/page-task", timeout=10).json()["state"] == "cancelled"

    # alerts Alertmanager posts to the gateway show up, and go when resolved
    assert d.find_element(By.ID, "alerts-none").is_displayed()
    note = alertmanager_note(("CerebellumOverruns", "warning", "firing", "control loop overruns"))
    assert httpx.post(f"{g.url}/alerts/webhook", json=note, timeout=10, headers=ALERTS_AUTH).status_code == 200
    wait.until(lambda _: [e.text for e in d.find_elements(By.CSS_SELECTOR, "#alerts-list .name")]
               == ["CerebellumOverruns"])
    assert d.find_element(By.CSS_SELECTOR, "#alerts-list .summary").text == "control loop overruns"
    assert d.find_element(By.CSS_SELECTOR, "#alerts-list .severity").text == "WARNING"
    assert not d.find_element(By.ID, "alerts-none").is_displayed()
    note = alertmanager_note(("CerebellumOverruns", "warning", "resolved", "control loop overruns"))
    assert httpx.post(f"{g.url}/alerts/webhook", json=note, timeout=10, headers=ALERTS_AUTH).status_code == 200
    wait.until(lambda _: d.find_element(By.ID, "alerts-none").is_displayed())
    assert not d.find_elements(By.CSS_SELECTOR, "#alerts-list li")

    # nothing on the page came from outside this gateway
    urls = js("return performance.getEntriesByType('resource').map(e => e.name)")
    assert urls and all(u.startswith(g.url) for u in urls), urls


# The page's colours (app.js BRAIN_COLOURS, MAP_PALETTE) as RGBA.
PATH_RGBA, FREE_RGBA, UNDRAWN_RGBA = (224, 64, 251, 255), (36, 48, 66, 255), (0, 0, 0, 0)


def test_page_draws_the_brain_map_path_target_and_pose(thinking_robot: tuple[Robot, StandinBrain],
                                                       start_gateway: Callable[..., Gateway], browser: Any) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    robot, _ = thinking_robot
    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, rate_limit_per_min=0)
    d = browser
    d.get(g.url + "/")
    try:
        assert httpx.post(f"{g.url}/instruction", json={"text": "explore the arena"}, timeout=10).status_code == 202
        WebDriverWait(d, 60, poll_frequency=0.3).until(lambda _: d.find_element(By.ID, "brain-card").is_displayed())
    finally:
        httpx.post(f"{g.url}/stop", timeout=10)
    # pixels at world points of the canvas, through the page's own odometry-frame -> canvas transform
    pixels: list[list[int]] = d.execute_script("""
        const ctx = document.getElementById('brainmap').getContext('2d');
        return arguments[0].map(([x, y]) => {
            const [px, py] = brainView.toCanvas(x, y);
            return [...ctx.getImageData(Math.round(px), Math.round(py), 1, 1).data];
        });""", [[a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
                 for a, b in pairwise(BRAIN_PATH) for f in (0.1 + 0.04 * i for i in range(21))]
                + [[-1.5, 0.5], [1.5, -1.0], [1.5, 1.0]])
    on_path = pixels[:-3]
    free_west, free_south_east, unknown_north_east = pixels[-3:]
    # the path is drawn along its points (the robot's live dot may cover one or two of them)
    assert sum(tuple(p) == PATH_RGBA for p in on_path) >= len(on_path) - 2, on_path
    # the map is drawn at its extent with row 0 at the lowest y: the unknown quadrant (x > 1, y > 0) is left
    # undrawn, the free cells south of it and west are in the free colour
    assert tuple(free_west) == FREE_RGBA and tuple(free_south_east) == FREE_RGBA, pixels[-3:]
    assert tuple(unknown_north_east) == UNDRAWN_RGBA, pixels[-3:]
    assert "explore" in d.find_element(By.ID, "brain-info").text
    # the view shows the explored part (4 m of the 10 m map) across most of the canvas, not the whole map
    span = d.execute_script("return brainView.toCanvas(2, 0)[0] - brainView.toCanvas(-2, 0)[0]")
    assert span > 0.6 * 480, span
    # a path that leaves the map (planned into unknown space beyond it) is still drawn: the view grows to hold it
    beyond = d.execute_script("""
        renderDebug({debug: Object.assign({}, brainView.debug, {path: [[-1, -1], [3, -1]]}), sim_time: 1});
        const [px, py] = brainView.toCanvas(2.5, -1), c = document.getElementById('brainmap');
        return [px > 0 && px < c.width, [...c.getContext('2d').getImageData(Math.round(px), Math.round(py), 1, 1).data]];
        """)
    assert beyond[0] and tuple(beyond[1]) == PATH_RGBA, beyond


def test_page_shows_the_arms_cameras_state_last_action_and_interventions(arm_gateway: Gateway,
                                                                        browser: Any) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    g = arm_gateway
    d = browser
    d.get(g.url + "/")
    wait = WebDriverWait(d, 60, poll_frequency=0.3)
    js = d.execute_script
    # one live image per arm camera, each decoded at the sim's size
    wait.until(lambda _: js("""return [...document.querySelectorAll('#arm-cams img')]
        .map(i => [i.dataset.camera, i.naturalWidth, i.naturalHeight])""")
               == [[name, 128, 128] for name in ARM.camera_names])
    assert d.find_element(By.ID, "arm-cams-card").is_displayed() and d.find_element(By.ID, "arm-card").is_displayed()
    # the mobile base's camera, lidar plot, twist and lidar rows are gone, and its camera is not streamed
    for gone in ("camera-card", "lidar-card", "st-twist", "st-lidar"):
        assert not d.find_element(By.ID, gone).is_displayed(), gone
    assert js("return document.getElementById('camera').getAttribute('src')") is None
    # the arm state, named as the sim names it, with numbers
    rows = """return [...document.querySelectorAll('#arm-state tr')]
        .map(r => [r.querySelector('th').textContent, r.querySelector('td').textContent])"""  # redrawn every tick
    wait.until(lambda _: [name for name, _ in js(rows)] == list(ARM.state_names))
    values = [v for _, v in js(rows)]
    assert all(v != "—" and float(v) == float(v) for v in values), values
    # the last action (named from the spec) and the interventions, as the cerebellum's status carries them
    shown = js("""
        renderStatus(Object.assign({}, state.status, {robot_kind: 'arm', last_action: [0.5, 0, -0.25, 0, 0, 0, 1],
                                                      interventions: {clipped: 3, workspace: 1, watchdog: 0}}));
        return [[...document.querySelectorAll('#arm-action th')].map(e => e.textContent),
                [...document.querySelectorAll('#arm-action td')].map(e => e.textContent),
                document.getElementById('arm-interventions').textContent];""")
    assert shown[0] == list(ARM.action_names), shown
    assert shown[1] == ["0.500", "0.000", "-0.250", "0.000", "0.000", "0.000", "1.000"], shown
    assert shown[2] == "clipped 3 · workspace 1", shown
    # the instruction box and stop work as for the mobile base
    d.find_element(By.CSS_SELECTOR, ".arm-only .example").click()
    wait.until(lambda _: d.find_element(By.ID, "st-instruction").text == "lift the cube")
    d.find_element(By.ID, "stop").click()
    wait.until(lambda _: "robot stopped" in d.find_element(By.ID, "st-instruction").text)
    urls = js("return performance.getEntriesByType('resource').map(e => e.name)")
    assert urls and all(u.startswith(g.url) for u in urls), urls


def test_page_asks_for_the_token_when_the_gateway_needs_one(
        robot: Robot, start_gateway: Callable[..., Gateway], browser: Any) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    g = start_gateway(cerebellum_addr=robot.cerebellum_addr, sim_addr=robot.sim_addr, token="pagetoken")
    d = browser
    d.get(g.url + "/")
    d.execute_script("localStorage.clear()")
    d.refresh()
    wait = WebDriverWait(d, 30, poll_frequency=0.2)
    d.find_element(By.CSS_SELECTOR, ".example").click()
    wait.until(lambda _: "401" in d.find_element(By.ID, "result").text)
    assert d.find_element(By.ID, "token-row").is_displayed()
    d.find_element(By.ID, "token").send_keys("pagetoken")
    d.find_element(By.ID, "token-save").click()
    d.find_element(By.CSS_SELECTOR, ".example").click()
    wait.until(lambda _: d.find_element(By.ID, "st-instruction").text == "go to the white cylinder")
    d.find_element(By.ID, "stop").click()
    wait.until(lambda _: d.find_element(By.ID, "st-source").text == "STOP")


def test_api_docs_render_offline(open_gateway: Gateway, browser: Any) -> None:
    """Swagger UI at /docs draws every operation from assets this gateway serves (no CDN: robots
    and labs are often offline)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    g = open_gateway
    d = browser
    d.get(g.url + "/docs")
    WebDriverWait(d, 30, poll_frequency=0.2).until(lambda _: d.find_elements(By.CSS_SELECTOR, ".opblock"))
    paths = {e.text for e in d.find_elements(By.CSS_SELECTOR, ".opblock-summary-path")}
    assert {"/instruction", "/stop", "/status"} <= paths, paths
    urls = d.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert urls and all(u.startswith(g.url) for u in urls), urls
