"""``comet-hil campaign FILE.yaml [--executor local|ray] [--out DIR]`` runs a campaign here,
without the service; ``--submit URL`` posts it to a service instead.

Exit status: 0 when the campaign completed and its verdict passed, 1 when a run failed, a
threshold was violated or the baseline regressed (the nightly job's signal), 2 on a bad
file or a refused submission.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

__all__ = ["campaign_main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="comet-hil campaign", description=__doc__.splitlines()[0])
    p.add_argument("file", type=Path, help="campaign YAML (e.g. campaigns/demo.yaml)")
    p.add_argument("--executor", choices=("local", "ray"), default=None)
    p.add_argument("--workers", type=int, default=None, help="local worker processes")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (ray://… or auto)")
    p.add_argument("--out", type=Path, default=Path("runs/campaigns"))
    p.add_argument("--db", default=None, help="store URL (default: sqlite in --out)")
    p.add_argument("--seeds", type=int, default=None, help="override monte_carlo.seeds")
    p.add_argument("--runner", default=None, help="override the run function (module:callable)")
    p.add_argument("--update-baseline", action="store_true", help="write the baseline file")
    p.add_argument("--submit", metavar="URL", default=None, help="post to a service instead")
    p.add_argument("--record-history", action="store_true",
                   help="store the metrics with the commit in the history table of --db")
    p.add_argument("--commit", default=None, help="the commit to record (default: git HEAD)")
    return p


def _submit(url: str, text: str) -> int:
    import httpx

    token = os.environ.get("COMET_HIL_API_TOKEN")
    if not token:
        print("comet-hil campaign: error: set COMET_HIL_API_TOKEN to submit", file=sys.stderr)
        return 2
    r = httpx.post(
        url.rstrip("/") + "/campaigns",
        content=text.encode(),
        headers={"Authorization": f"Bearer {token}", "Content-Type": "application/x-yaml"},
        timeout=30,
    )
    if r.status_code != 202:
        print(f"comet-hil campaign: refused ({r.status_code}): {r.text}", file=sys.stderr)
        return 2
    body = r.json()
    print(f"submitted {body['id']} ({body['n_runs']} runs): {url.rstrip('/')}{body['location']}")
    return 0


def _record_history(store: object, campaign_id: str, commit: str | None) -> None:
    from harness.campaigns.history import HistoryStore, checkout_commit

    dirty = False
    if commit is None:
        commit, dirty = checkout_commit()
    history = HistoryStore(store)  # type: ignore[arg-type]
    entry = history.record(campaign_id, commit, dirty)
    n = len(history.entries(entry.campaign_name))
    print(f"history: {entry.campaign_name} night {n} recorded at commit {commit[:12]}"
          f"{' (dirty)' if dirty else ''}")


def campaign_main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    from sqlalchemy.exc import SQLAlchemyError

    from harness.campaigns.engine import CampaignEngine
    from harness.campaigns.schema import load_campaign
    from harness.campaigns.store import Store
    from harness.campaigns.thresholds import baseline_from_verdict, evaluate, write_baseline
    from renderer.config_yaml import ConfigError

    try:
        text = args.file.read_text()
        if args.submit:
            return _submit(args.submit, text)
        campaign = load_campaign(args.file)
        ex = campaign.executor.model_copy(
            update={
                k: v
                for k, v in {
                    "kind": args.executor,
                    "workers": args.workers,
                    "address": args.ray_address,
                }.items()
                if v is not None
            }
        )
        update: dict[str, object] = {"executor": ex}
        if args.seeds is not None:
            update["monte_carlo"] = campaign.monte_carlo.model_copy(update={"seeds": args.seeds})
        if args.runner is not None:
            update["runner"] = args.runner
        campaign = campaign.model_validate(
            {
                **campaign.model_dump(),
                **{
                    k: (v.model_dump() if hasattr(v, "model_dump") else v)
                    for k, v in update.items()
                },
            }
        )
        args.out.mkdir(parents=True, exist_ok=True)
        store = Store(args.db or f"sqlite:///{(args.out / 'campaigns.db').resolve()}")
        engine = CampaignEngine(store, args.out)
        cid = engine.create(campaign, text, args.file.parent, str(args.file))
    except (ConfigError, OSError) as err:
        print(f"comet-hil campaign: error: {err}", file=sys.stderr)
        return 2
    print(f"campaign {campaign.name} ({cid}): {campaign.n_runs()} runs, {ex.kind} executor")
    try:
        status = engine.run(cid)
        view = store.get_campaign(cid)
        assert view is not None
        for check in (view.verdict or {}).get("checks", []):
            print(f"  {'PASS' if check['passed'] else 'FAIL'}  {check['reason']}")
        if view.error:
            print(f"  error: {view.error}")
        print(f"{status}: {json.dumps(view.counts)}; report {(view.report or {}).get('html')}")
        if args.record_history:
            try:
                _record_history(store, cid, args.commit)
            except (ValueError, SQLAlchemyError) as err:  # the verdict still decides the exit
                print(f"comet-hil campaign: history not recorded: {err}", file=sys.stderr)
        if args.update_baseline and campaign.baseline is not None and status == "completed":
            runs = store.runs(cid)
            verdict = evaluate(campaign, [(r.run_index, r.status, r.metrics) for r in runs])
            path = args.file.parent / campaign.baseline.path
            write_baseline(path, baseline_from_verdict(verdict))
            print(f"baseline written to {path}")
            return 0
        return 0 if status == "completed" and view.passed else 1
    finally:
        store.close()


if __name__ == "__main__":
    raise SystemExit(campaign_main())
