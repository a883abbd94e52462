"""No credential reaches a log: `?token=` values and bearer tokens are masked in log records.

Browsers cannot set headers on a websocket, so user and rover tokens travel as `?token=`, and
the server's access log (uvicorn's, which also logs each websocket it accepts) writes paths
with their query. The filter rewrites each record's message before any handler formats it.
"""

from __future__ import annotations

import logging
import re

MASK = "[redacted]"
# token=..., access_token=..., rover_token=... in a query; "Bearer ..." anywhere
_SECRET = re.compile(r"((?:^|[?&;\s\"'])[\w-]*token=)[^&\s\"';]+|(Bearer\s+)[\w.~+/=-]+", re.I)
LOGGERS = ("uvicorn.access", "uvicorn.error", "uvicorn", "websockets", "server", "fastapi")


def redact(text: str) -> str:
    return _SECRET.sub(lambda m: f"{m.group(1) or m.group(2)}{MASK}", text)


class RedactCredentials(logging.Filter):
    """Masks the message and each of its arguments in place (uvicorn's access formatter reads
    the arguments one by one, so they keep their number and places)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {
                k: redact(v) if isinstance(v, str) else v for k, v in record.args.items()
            }
        return True


_FILTER = RedactCredentials()


def install_log_redaction() -> None:
    """On the loggers that may see a request's URL (idempotent)."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)
