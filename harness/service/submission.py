"""A submitted body → a campaign the service will run, bounded in size, shape and time.

JSON is parsed with integer digits capped and NaN/Infinity refused, then checked for depth,
value count and string length (the same bounds YAML gets from
:class:`renderer.config_yaml.YamlLimits`); YAML goes through the bounded loader. Then the
campaign is validated and admitted (:func:`harness.service.admission.admit`). The route runs
all of it in a worker thread under ``parse_timeout_s``, so the event loop keeps answering.

Assumptions and limitations: a thread cannot be killed; the bounds keep any one parse short,
and the time-out frees the request, not the thread.
"""

from __future__ import annotations

import json
from typing import Any

from harness.campaigns.schema import Campaign, campaign_from_data
from harness.service.admission import admit, excerpt
from harness.service.settings import Settings
from renderer.config_yaml import ConfigError, LineMap, YamlLimits, load_yaml_with_lines

__all__ = ["JSON_TYPES", "YAML_TYPES", "excerpt", "parse_submission"]

JSON_TYPES = ("application/json",)
YAML_TYPES = ("application/x-yaml", "application/yaml", "text/yaml", "text/plain")
SOURCE = "<request>"


def _bounded_int(limits: YamlLimits) -> Any:
    def parse(s: str) -> int:
        if len(s) > limits.max_int_digits:
            raise ValueError(f"an integer of {len(s)} digits (limit {limits.max_int_digits})")
        return int(s)

    return parse


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def check_shape(data: Any, limits: YamlLimits) -> None:
    """Depth, value count and string length of parsed JSON, iteratively."""
    count = 0
    stack: list[tuple[Any, int]] = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        count += 1
        if count > limits.max_nodes:
            raise ConfigError(SOURCE, [(None, "", f"more than {limits.max_nodes} values")])
        if isinstance(node, str) and len(node) > limits.max_scalar_chars:
            msg = f"a string of {len(node)} characters (limit {limits.max_scalar_chars})"
            raise ConfigError(SOURCE, [(None, "", msg)])
        if isinstance(node, dict | list):
            if depth > limits.max_depth:
                msg = f"nesting deeper than {limits.max_depth} levels"
                raise ConfigError(SOURCE, [(None, "", msg)])
            items = [*node.keys(), *node.values()] if isinstance(node, dict) else node
            stack.extend((v, depth + 1) for v in items)


def _parse_json(text: str, limits: YamlLimits) -> Any:
    try:
        data = json.loads(
            text, parse_int=_bounded_int(limits), parse_constant=_refuse_constant
        )
    except json.JSONDecodeError as err:
        raise ConfigError(SOURCE, [(err.lineno, "", f"not valid JSON: {err.msg}")]) from None
    except RecursionError:
        msg = f"not valid JSON: nesting deeper than {limits.max_depth} levels"
        raise ConfigError(SOURCE, [(None, "", msg)]) from None
    except ValueError as err:
        raise ConfigError(SOURCE, [(None, "", f"not valid JSON: {err}")]) from None
    check_shape(data, limits)
    return data


def parse_submission(body: bytes, ctype: str, settings: Settings) -> tuple[Campaign, str]:
    """The admitted campaign and the body's text; ConfigError (→ 422) for anything refused."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(SOURCE, [(None, "", f"body is not UTF-8 (byte {err.start})")]) from None
    limits = settings.yaml_limits()
    if ctype in JSON_TYPES:
        data, lines = _parse_json(text, limits), LineMap({})
    else:
        data, lines = load_yaml_with_lines(text, SOURCE, limits)
    campaign = campaign_from_data(data, lines, SOURCE)
    return admit(campaign, lines, settings, SOURCE), text
