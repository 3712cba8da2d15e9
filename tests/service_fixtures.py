"""Service test helpers: settings for a test service, a uvicorn subprocess on a free port."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
from campaign_fixtures import DATA_DIR, TESTS_DIR, TOY_RUNNER

from harness.service.settings import Settings

TOKEN = "test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
YAML = {**AUTH, "Content-Type": "application/x-yaml"}
REPO = TESTS_DIR.parent


def service_settings(tmp: Path, db_url: str | None = None) -> Settings:
    return Settings(
        environment="test",
        api_token=TOKEN,
        database_url=db_url or f"sqlite:///{tmp / 'service.db'}",
        data_dir=tmp / "data",
        campaigns_dir=DATA_DIR,
        allowed_runners=(TOY_RUNNER,),
        benches=("bench-a", "bench-b"),
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_service(tmp: Path, db_url: str, port: int, campaigns_dir: Path = DATA_DIR,
                  runners: str = TOY_RUNNER,
                  allowed_paths: tuple[Path, ...] = ()) -> subprocess.Popen[bytes]:
    """``comet-hil serve`` as a real uvicorn subprocess (own session, so a SIGKILL of its
    process group also takes its worker processes, like a machine crash)."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS_DIR)]),
        "COMET_HIL_ENVIRONMENT": "test",
        "COMET_HIL_API_TOKEN": TOKEN,
        "COMET_HIL_RUNNERS": runners,
        "COMET_HIL_BENCHES": "bench-a",
        "COMET_HIL_ALLOWED_PATHS": os.pathsep.join(str(p) for p in allowed_paths),
    }
    with open(tmp / f"service_{port}.log", "ab") as log:  # the child keeps its own copy
        proc = subprocess.Popen(
            [sys.executable, "-m", "harness.service.cli", "--host", "127.0.0.1", "--port",
             str(port), "--db", db_url, "--data-dir", str(tmp / "data"), "--campaigns-dir",
             str(campaigns_dir)],
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=REPO,
        )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        if proc.poll() is not None:
            raise RuntimeError(f"service exited with {proc.returncode}: "
                               f"{(tmp / f'service_{port}.log').read_text()[-2000:]}")
        time.sleep(0.2)
    proc.kill()
    raise RuntimeError("service did not answer /health within 60 s")


def headless_chrome(window_size: str) -> Any:
    """Debian's chromium through its chromedriver (Selenium), headless, with a window of
    ``window_size`` ("W,H" px); the caller quits it."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = "/usr/bin/chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                f"--window-size={window_size}"):
        opts.add_argument(arg)
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=opts)
