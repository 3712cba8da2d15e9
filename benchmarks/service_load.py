"""Load on the REST service over loopback: 50 concurrent status pollers and 5 concurrent
submitters for --duration seconds (default 60) against a real uvicorn subprocess.

Prints a table (requests, errors, p50/p99 latency of the status reads and of submissions)
and writes benchmarks/results/service_load.json. Submissions are the tests' 2-run toy
campaign (a 32×32 coma render per run); each submitter waits --submit-interval between
posts, so the backlog stays bounded. Only 127.0.0.1 is used.

First, a hostile phase (--hostile-duration, default 20 s): --hostile-submitters clients post
refused bodies back to back (an alias bomb, one inside a grid value, 50 000-deep nesting,
a 6000-digit integer, a 900 KB description, 560 KB of 9 000 grid keys, 3 000 grid keys
just under the value bound, paths out of the roots) while one client reads GET /health
every 20 ms: the p50/p99 of those reads is ``health_*_ms_during_hostile_submit`` (the
issue's bound: p99 ≤ 200 ms), next to the same reads with no submissions
(``health_*_ms_idle``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parent.parent
TESTS = REPO / "tests"
TOKEN = "load-test-token-0123456789"
RUNNER = "campaign_toy_runner:run_spec"
CAMPAIGN = (
    "name: load\nscenario: toy_scenario.yaml\nrunner: campaign_toy_runner:run_spec\n"
    "vary:\n  grid: {comet.activity: [0.5, 1.0]}\nmetrics: [peak_i_over_f]\n"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _start(tmp: Path, port: int) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS)]),
           "COMET_HIL_ENVIRONMENT": "test", "COMET_HIL_API_TOKEN": TOKEN,
           "COMET_HIL_RUNNERS": RUNNER}
    with open(tmp / "service.log", "ab") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "harness.service.cli", "--host", "127.0.0.1", "--port",
             str(port), "--db", f"sqlite:///{tmp / 'load.db'}", "--data-dir", str(tmp / "data"),
             "--campaigns-dir", str(TESTS / "campaign_data")],
            env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=REPO)
    for _ in range(300):
        try:
            if httpx.get(f"http://127.0.0.1:{port}/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    raise RuntimeError("the service did not start")


async def _load(base: str, duration_s: float, pollers: int, submitters: int,
                interval_s: float) -> dict[str, object]:
    headers = {"Authorization": f"Bearer {TOKEN}"}
    limits = httpx.Limits(max_connections=pollers + submitters + 5)
    async with httpx.AsyncClient(base_url=base, headers=headers, limits=limits,
                                 timeout=30) as client:
        r = await client.post("/campaigns", content=CAMPAIGN,
                              headers={"Content-Type": "application/x-yaml"})
        r.raise_for_status()
        ids = [r.json()["id"]]
        status_ms: list[float] = []
        submit_ms: list[float] = []
        errors: list[str] = []
        end = time.monotonic() + duration_s

        async def poll(k: int) -> None:
            while time.monotonic() < end:
                t0 = time.perf_counter()
                try:
                    resp = await client.get(f"/campaigns/{ids[k % len(ids)]}")
                    if resp.status_code != 200:
                        errors.append(f"status {resp.status_code}")
                except httpx.HTTPError as err:
                    errors.append(type(err).__name__)
                status_ms.append((time.perf_counter() - t0) * 1e3)

        async def submit() -> None:
            while time.monotonic() < end:
                t0 = time.perf_counter()
                try:
                    resp = await client.post("/campaigns", content=CAMPAIGN,
                                             headers={"Content-Type": "application/x-yaml"})
                    if resp.status_code == 202:
                        ids.append(resp.json()["id"])
                    else:
                        errors.append(f"submit {resp.status_code}")
                except httpx.HTTPError as err:
                    errors.append(type(err).__name__)
                submit_ms.append((time.perf_counter() - t0) * 1e3)
                await asyncio.sleep(interval_s)

        await asyncio.gather(*(poll(k) for k in range(pollers)),
                             *(submit() for _ in range(submitters)))
    s = np.asarray(status_ms)
    u = np.asarray(submit_ms)
    return {
        "duration_s": duration_s, "pollers": pollers, "submitters": submitters,
        "requests": int(s.size + u.size), "status_requests": int(s.size),
        "submissions": int(u.size), "errors": len(errors), "error_kinds": sorted(set(errors)),
        "p50_status_ms": float(np.percentile(s, 50)), "p99_status_ms": float(np.percentile(s, 99)),
        "p50_submit_ms": float(np.percentile(u, 50)), "p99_submit_ms": float(np.percentile(u, 99)),
        "status_rps": float(s.size / duration_s),
    }


def _bomb(levels: int = 9, width: int = 9) -> str:
    lines = ['a0: &a0 ["lol"]']
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [{','.join(f'*a{i - 1}' for _ in range(width))}]")
    return "\n".join(lines) + "\n"


def hostile_bodies() -> list[tuple[str, str]]:
    """(name, YAML body) of every hostile submission kind the issue measured."""
    many = "".join(f"  k{i}.x: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]\n"
                   for i in range(9000))
    return [
        ("alias_bomb", _bomb()),
        ("bomb_in_grid", "x:\n  " + _bomb(6).replace("\n", "\n  ") + "\n"
         + CAMPAIGN.replace("[0.5, 1.0]", "[*a6]")),
        ("deep_nesting", "name: x\ndescription: " + "[" * 50_000 + "]" * 50_000 + "\n"),
        ("huge_int", CAMPAIGN + "monte_carlo: {seeds: " + "9" * 6000 + "}\n"),
        ("long_description", CAMPAIGN + "description: " + "x" * 900_000 + "\n"),
        ("many_keys", "name: x\nscenario: toy_scenario.yaml\nvary:\n grid:\n" + many[:990_000]),
        ("wide_grid", "name: x\nscenario: toy_scenario.yaml\nvary:\n grid:\n" + many[:190_000]),
        ("path_escape", CAMPAIGN.replace("toy_scenario.yaml", "../../../../etc/passwd")),
    ]


async def _health_reads(client: httpx.AsyncClient, until: float) -> list[float]:
    out: list[float] = []
    while time.monotonic() < until:
        t0 = time.perf_counter()
        r = await client.get("/health")
        out.append((time.perf_counter() - t0) * 1e3)
        if r.status_code != 200:
            raise RuntimeError(f"/health answered {r.status_code}")
        await asyncio.sleep(0.02)
    return out


async def _hostile(base: str, duration_s: float, submitters: int) -> dict[str, object]:
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/x-yaml"}
    bodies = hostile_bodies()
    async with httpx.AsyncClient(base_url=base, timeout=60) as health_client, \
            httpx.AsyncClient(base_url=base, headers=headers, timeout=60) as client:
        idle = await _health_reads(health_client, time.monotonic() + min(5.0, duration_s))
        statuses: dict[str, int] = {}
        sent = 0
        end = time.monotonic() + duration_s

        async def submit(k: int) -> None:
            nonlocal sent
            i = k
            while time.monotonic() < end:
                name, body = bodies[i % len(bodies)]
                i += 1
                r = await client.post("/campaigns", content=body)
                sent += 1
                key = f"{name}:{r.status_code}"
                statuses[key] = statuses.get(key, 0) + 1

        results = await asyncio.gather(_health_reads(health_client, end),
                                       *(submit(k) for k in range(submitters)))
    during = np.asarray(results[0])
    accepted = sum(n for k, n in statuses.items() if k.endswith(":202") or k.startswith("5"))
    return {
        "hostile_duration_s": duration_s, "hostile_submitters": submitters,
        "hostile_submissions": sent, "hostile_statuses": dict(sorted(statuses.items())),
        "hostile_accepted_or_5xx": accepted,
        "health_reads_during_hostile_submit": int(during.size),
        "health_p50_ms_idle": float(np.percentile(idle, 50)),
        "health_p99_ms_idle": float(np.percentile(idle, 99)),
        "health_p50_ms_during_hostile_submit": float(np.percentile(during, 50)),
        "health_p99_ms_during_hostile_submit": float(np.percentile(during, 99)),
        "health_max_ms_during_hostile_submit": float(during.max()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=60.0, help="seconds of load")
    p.add_argument("--pollers", type=int, default=50)
    p.add_argument("--submitters", type=int, default=5)
    p.add_argument("--submit-interval", type=float, default=1.0, help="s between posts")
    p.add_argument("--hostile-duration", type=float, default=20.0, help="s of hostile posts")
    p.add_argument("--hostile-submitters", type=int, default=4)
    p.add_argument("--out", type=Path, default=REPO / "benchmarks/results/service_load.json")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="comet_hil_load_") as tmp:
        port = _free_port()
        proc = _start(Path(tmp), port)
        try:
            base = f"http://127.0.0.1:{port}"
            # Hostile first, on the quiet service: its /health figures are then the
            # submissions' effect, not that of the load phase's campaigns still running.
            res = asyncio.run(_hostile(base, args.hostile_duration, args.hostile_submitters))
            res.update(asyncio.run(_load(base, args.duration, args.pollers, args.submitters,
                                         args.submit_interval)))
            res["cpu_count"] = os.cpu_count()
            res["loadavg_1min_at_end"] = os.getloadavg()[0]
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=30)
    print(f"{'quantity':<24}{'value':>12}")
    for k in ("duration_s", "pollers", "submitters", "requests", "status_requests",
              "submissions", "errors", "p50_status_ms", "p99_status_ms", "p50_submit_ms",
              "p99_submit_ms", "status_rps", "hostile_submissions", "hostile_accepted_or_5xx",
              "health_reads_during_hostile_submit", "health_p50_ms_idle", "health_p99_ms_idle",
              "health_p50_ms_during_hostile_submit", "health_p99_ms_during_hostile_submit",
              "health_max_ms_during_hostile_submit", "loadavg_1min_at_end"):
        v = res[k]
        print(f"{k:<38}{v:>12.1f}" if isinstance(v, float) else f"{k:<38}{v:>12}")
    for k, n in res["hostile_statuses"].items():  # type: ignore[union-attr]
        print(f"  {k:<36}{n:>12}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    ok = res["errors"] == 0 and res["hostile_accepted_or_5xx"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
