"""The web page in a real headless Chromium (Debian's chromium + chromedriver, Selenium):
submit a campaign on the page, watch it finish, see its plots and report link, screenshot."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from campaign_fixtures import toy_campaign_text
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions as ec
from selenium.webdriver.support.ui import WebDriverWait
from service_fixtures import TOKEN, free_port, headless_chrome, start_service


@pytest.mark.slow
def test_page_submits_and_shows_a_finished_campaign(tmp_path: Path) -> None:
    """Validation Test Description: on the served page, entering the token and submitting a
    4-run campaign's YAML lists it; the detail view follows its event stream until the
    status reads 'completed' with 4/4 runs and shows ≥ 1 plot image decoded by the browser
    (naturalWidth > 0) and the report link. The screenshot goes to $COMET_HIL_ARTIFACTS
    (default: the test's tmp dir)."""
    port = free_port()
    proc = start_service(tmp_path, f"sqlite:///{tmp_path / 'web.db'}", port)
    try:
        driver = headless_chrome("1280,1400")
    except BaseException:  # no browser: stop the service before the error propagates
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
        raise
    try:
        driver.get(f"http://127.0.0.1:{port}/")
        token = driver.find_element(By.ID, "token")
        token.send_keys(TOKEN)
        driver.execute_script("arguments[0].dispatchEvent(new Event('change'))", token)
        yaml_box = driver.find_element(By.ID, "campaign-yaml")
        driver.execute_script("arguments[0].value = arguments[1]", yaml_box,
                              toy_campaign_text(name="browser-demo"))
        driver.find_element(By.ID, "submit").click()
        wait = WebDriverWait(driver, 60, poll_frequency=0.2)
        wait.until(ec.text_to_be_present_in_element((By.ID, "submit-status"), "accepted"))
        wait.until(lambda d: d.find_element(By.ID, "detail-status").get_attribute(
            "data-status") == "completed")
        assert "4/4 runs" in driver.find_element(By.ID, "detail-status").text
        wait.until(lambda d: d.execute_script(
            "return [...document.querySelectorAll('#plots img')].some(i => i.naturalWidth > 0)"))
        # The report is fetched after the plots are placed: wait for it rather than race it.
        wait.until(lambda d: d.find_element(By.ID, "report-link").is_displayed())
        assert driver.find_element(By.ID, "report-link").get_attribute("href").startswith("blob:")
        rows = driver.find_elements(By.CSS_SELECTOR, "#campaigns tbody tr")
        wait.until(lambda d: "completed" in d.find_element(By.ID, "campaigns").text)
        assert any("browser-demo" in r.text for r in rows)
        out = Path(os.environ.get("COMET_HIL_ARTIFACTS", tmp_path))
        out.mkdir(parents=True, exist_ok=True)
        shot = out / "service_web_page.png"
        assert driver.save_screenshot(str(shot))
        assert shot.stat().st_size > 1000
    finally:
        driver.quit()
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
