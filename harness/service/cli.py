"""``comet-hil serve --host --port --db URL``: the REST service under uvicorn."""

from __future__ import annotations

import argparse
import sys

__all__ = ["serve_main"]


def serve_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="comet-hil serve", description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--db", default=None, help="database URL (default: settings' sqlite file)")
    p.add_argument("--config", default=None, help="settings YAML (or COMET_HIL_CONFIG)")
    p.add_argument("--data-dir", default=None, help="where run outputs and reports go")
    p.add_argument("--campaigns-dir", default=None, help="where scenario paths resolve")
    p.add_argument("--ssl-certfile", default=None, help="serve HTTPS with this certificate")
    p.add_argument("--ssl-keyfile", default=None, help="… and this private key")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    import uvicorn

    from harness.service.app import create_app
    from harness.service.settings import SettingsError, load_settings

    try:
        settings = load_settings(
            args.config,
            database_url=args.db,
            data_dir=args.data_dir,
            campaigns_dir=args.campaigns_dir,
        )
    except (SettingsError, OSError) as err:  # SettingsError's text names keys, never values
        print(f"comet-hil serve: error: {err}", file=sys.stderr)
        return 2
    # The parser thread runs pure Python; a short GIL switch interval (default 5 ms) keeps
    # the event loop's wait for the GIL short, so /health answers while a body is parsed.
    sys.setswitchinterval(0.0005)
    # timeout_graceful_shutdown: open SSE streams must not hold SIGTERM up.
    uvicorn.run(
        create_app(settings),
        host=args.host,
        port=args.port,
        log_level="info",
        timeout_graceful_shutdown=max(1, int(settings.shutdown_grace_s)),
        ssl_certfile=args.ssl_certfile,
        ssl_keyfile=args.ssl_keyfile,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(serve_main())
