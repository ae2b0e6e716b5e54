"""The dashboard in a real browser: Debian's headless Chromium driven by Selenium.

Robots (the agent's interface stub), a router and the service run as processes; the browser
only reaches 127.0.0.1 (every other host name resolves to nothing). Screenshots go to the
test's tmp dir; ``SELFCAL_FLEET_SCREENSHOT=PATH`` also copies the fleet table's there and a
robot page's beside it as ``*-robot.png`` (how docs/img/fleet.png and fleet-robot.png are made).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path

from selenium import webdriver
from selenium.webdriver.chrome.service import Service as DriverService
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from tests.fleet_harness import router, service, wait_for
from tests.zenoh_harness import client_config, get, open_session, stub, write_config

ROBOTS = ("jarvis-01", "jarvis-02")
WATCHED = "jarvis-03"
CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@contextlib.contextmanager
def browser():
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--window-size=1500,900",
                "--no-first-run", "--disable-background-networking", "--disable-sync",
                "--disable-component-update", "--disable-default-apps",
                "--disable-features=Translate,OptimizationHints,MediaRouter",
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"):
        options.add_argument(arg)
    driver = webdriver.Chrome(options=options, service=DriverService(executable_path=DRIVER))
    try:
        yield driver
    finally:
        driver.quit()


def calibrate(session, robot: str, seconds: float) -> dict:
    [(ok, reply)] = get(session, f"selfcal/{robot}/trigger", json.dumps(
        {"schema": 1, "action": "calibrate", "seconds": seconds}).encode())
    assert ok and reply["accepted"], reply
    return reply


def texts(driver, css: str) -> list[str]:
    """The text of every element matching ``css``, read in one go (pages redraw every 2 s)."""
    return driver.execute_script(
        "return [...document.querySelectorAll(arguments[0])].map(e => e.innerText)", css)


def attrs(driver, css: str, name: str) -> list[str]:
    return driver.execute_script("return [...document.querySelectorAll(arguments[0])]"
                                 ".map(e => e.getAttribute(arguments[1]))", css, name)


def count(driver, css: str) -> int:
    return driver.execute_script("return document.querySelectorAll(arguments[0]).length", css)


def test_the_dashboard_lists_robots_draws_plots_and_shows_a_new_rejection(tmp_path):
    with router() as endpoint, contextlib.ExitStack() as stack:
        cfg = write_config(tmp_path / "robot.json5", client_config(endpoint))
        for robot in ROBOTS:
            stack.enter_context(stub(cfg, robot, "--job-seconds", "0.2"))
        svc = stack.enter_context(service(endpoint, tmp_path / "fleet.sqlite"))
        client = open_session(client_config(endpoint))
        stack.callback(client.close)
        # An accepted result on jarvis-01, so its newest result is no longer the rejected one.
        job = calibrate(client, ROBOTS[0], 60)["job"]
        wait_for("accepted result stored", lambda: any(
            e.get("job") == job for e in svc.entries(ROBOTS[0])))
        drift = {"schema": 1, "robot": ROBOTS[1], "drifted": ["laser_yaw"],
                 "z": {"laser_yaw": 6.1, "laser_x": 1.2}, "estimate": {"laser_yaw": 0.028},
                 "in_force": "cal-0", "since": "2026-12-17T09:00:00+00:00",
                 "watch": ["w-1", "w-2"], "mode": "propose", "applied": None}
        client.put(f"selfcal/{ROBOTS[1]}/drift", json.dumps(drift).encode())
        wait_for("drift stored", lambda: svc.api(f"/api/robots/{ROBOTS[1]}")["drift"])
        # A third robot played by this session: alive, a status, watch windows with z.
        windows = [{"id": f"w-{i}", "verdict": "consistent", "created": f"2026-12-17T0{i}:00:00Z",
                    "z": {"laser_yaw": 0.5 * i - 1.0}} for i in range(5)]
        watch = client.declare_queryable(f"selfcal/{WATCHED}/watch", lambda q: q.reply(
            f"selfcal/{WATCHED}/watch", json.dumps({"windows": windows}).encode()))
        token = client.liveliness().declare_token(f"selfcal/{WATCHED}/alive")
        stack.callback(watch.undeclare)
        stack.callback(token.undeclare)
        client.put(f"selfcal/{WATCHED}/status", json.dumps(
            {"schema": 1, "robot": WATCHED, "state": "recording", "calibration": None}).encode())
        wait_for("third robot", lambda: (r := svc.maybe(f"/api/robots/{WATCHED}")) and r["alive"])
        driver = stack.enter_context(browser())
        wait = WebDriverWait(driver, 30, poll_frequency=0.2)

        driver.get(svc.url + "/")
        wait.until(lambda d: count(d, "#fleet tbody tr") == 3)
        assert attrs(driver, "#fleet tbody tr", "data-robot") == [*ROBOTS, WATCHED]
        rows = texts(driver, "#fleet tbody tr")
        assert "accepted cal-2" in rows[0] and "laser_yaw" in rows[1]
        assert not any(a.startswith(f"{ROBOTS[0]}: rejected") for a in texts(driver, "#alerts li"))
        # A rejected result (a window too short for the stub) raises an alert, live.
        calibrate(client, ROBOTS[0], 10)
        wait.until(lambda d: any(a.startswith(f"{ROBOTS[0]}: rejected — cal-3 rejected")
                                 for a in texts(d, "#alerts li")))
        assert any(a.startswith(f"{ROBOTS[1]}: drift") for a in texts(driver, "#alerts li"))
        # Sorting by robot, descending, and filtering.
        driver.find_element(By.CSS_SELECTOR, '#fleet th[data-key="robot"]').click()
        wait.until(lambda d: attrs(d, "#fleet tbody tr", "data-robot")[:1] == [WATCHED])
        driver.find_element(By.ID, "filter").send_keys("cal-3")
        wait.until(lambda d: count(d, "#fleet tbody tr") == 1)
        driver.find_element(By.ID, "filter").clear()
        driver.find_element(By.ID, "filter").send_keys(" ")  # clear() fires no input event
        wait.until(lambda d: count(d, "#fleet tbody tr") == 3)
        shot = tmp_path / "fleet.png"
        assert driver.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
        if os.environ.get("SELFCAL_FLEET_SCREENSHOT"):
            shutil.copy(shot, os.environ["SELFCAL_FLEET_SCREENSHOT"])

        driver.get(svc.url + f"/robots/{ROBOTS[0]}")
        wait.until(lambda d: count(d, "#plots svg.plot") == 6)
        marks = driver.execute_script(
            "return [...document.querySelectorAll('#plots svg.plot')].map(p => [p.dataset.param,"
            " p.querySelectorAll('line.bar').length, p.querySelectorAll('path.rej').length,"
            " p.querySelectorAll('circle.acc').length])")
        assert {m[0] for m in marks} >= {"laser_yaw", "wheel_diameter"}
        # cal-0..cal-3: a 2-sigma bar each; cal-1 and cal-3 rejected, cal-0 and cal-2 accepted
        assert [m[1:] for m in marks] == [[4, 2, 2]] * 6
        assert count(driver, "#history tbody tr") == 4
        assert driver.save_screenshot(str(tmp_path / "robot-01.png"))
        if os.environ.get("SELFCAL_FLEET_SCREENSHOT"):
            docs = Path(os.environ["SELFCAL_FLEET_SCREENSHOT"])
            shutil.copy(tmp_path / "robot-01.png", docs.with_name(docs.stem + "-robot.png"))

        driver.get(svc.url + f"/robots/{ROBOTS[1]}")
        wait.until(lambda d: count(d, "#zplot svg.plot") == 2)
        assert set(attrs(driver, "#zplot svg.plot", "data-param")) == {"laser_yaw", "laser_x"}
        assert driver.save_screenshot(str(tmp_path / "robot-02.png"))

        # The robot's own watch windows (asked live): one z plot, a point per window.
        driver.get(svc.url + f"/robots/{WATCHED}")
        wait.until(lambda d: count(d, "#zplot svg.plot circle") == 5)
        assert attrs(driver, "#zplot svg.plot", "data-param") == ["laser_yaw"]
        assert driver.save_screenshot(str(tmp_path / "robot-03.png"))
