"""The web page's tests: a real mosquitto (the service's tests' fixture) and a real headless Chromium."""

import shutil

import pytest

from tests.gcs.service.conftest import broker  # noqa: F401 (a fixture)


@pytest.fixture
def browser(tmp_path):
    """Headless Chromium driven by selenium (Debian's ``chromium`` and ``chromium-driver``; .ci/run installs
    them when missing), 1200 x 800; quit afterwards."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    binary, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if binary is None or driver is None:
        pytest.fail("Chromium is not installed: apt-get install chromium chromium-driver (.ci/run does)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1200,800",
                f"--user-data-dir={tmp_path / 'chromium-profile'}"):
        opts.add_argument(arg)
    d = webdriver.Chrome(service=Service(driver), options=opts)
    d.set_page_load_timeout(30)
    yield d
    d.quit()
