"""The REST service: campaigns over HTTP, progress as Server-Sent Events, a small web page."""

from harness.service.app import create_app
from harness.service.settings import Settings

__all__ = ["Settings", "create_app"]
