"""Under CI a missing Chromium or Playwright fails the browser tests (tests/helpers.py)."""

from __future__ import annotations

import importlib

import pytest
from helpers import require_browser

import server.headless


def test_missing_chromium_fails_under_ci(monkeypatch, tmp_path):
    monkeypatch.setattr(server.headless, "CHROMIUM", str(tmp_path / "no-chromium"))
    monkeypatch.setenv("CI", "true")
    with pytest.raises(RuntimeError, match="CI must run the browser tests"):
        require_browser()


def test_missing_chromium_skips_outside_ci(monkeypatch, tmp_path):
    monkeypatch.setattr(server.headless, "CHROMIUM", str(tmp_path / "no-chromium"))
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception):
        require_browser()


def test_missing_playwright_fails_under_ci(monkeypatch):
    real = importlib.import_module

    def without_playwright(name: str, package: str | None = None):
        if name.startswith("playwright"):
            raise ImportError(f"no module named {name!r}")
        return real(name, package)

    monkeypatch.setenv("CI", "true")
    monkeypatch.setattr(importlib, "import_module", without_playwright)
    with pytest.raises(RuntimeError, match="playwright.sync_api is missing"):
        require_browser()
