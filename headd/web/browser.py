"""A headless browser on the page: Debian's chromium driven by selenium, for the page's
test and ``headd bench images --page`` (selenium is a test extra; chromium and its
driver come from apt)."""

from __future__ import annotations

import shutil
from typing import Any

INSTALL = ("needs Debian's chromium and chromium-driver (apt-get install chromium "
           "chromium-driver) and selenium (pip install -e \".[test]\")")


class BrowserMissing(RuntimeError):
    """No chromium, chromedriver or selenium here."""


def headless_chromium(width: int = 1180, height: int = 900) -> Any:
    """A selenium driver of a headless chromium window of this size (quit it when done);
    :class:`BrowserMissing` saying how to install what is missing."""
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        raise BrowserMissing(INSTALL) from None
    if chromium is None or driver is None:
        raise BrowserMissing(INSTALL)
    options = webdriver.ChromeOptions()
    # --no-sandbox: chromium's sandbox refuses to run as root (CI, containers).
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}"):
        options.add_argument(arg)
    options.binary_location = chromium
    browser = webdriver.Chrome(service=Service(driver), options=options)
    browser.set_script_timeout(10)
    return browser
