"""Keep tokens out of the service's log: a WebSocket carries its token in ``?token=``, and the
server's access lines print the query string."""

from __future__ import annotations

import logging
import re

TOKEN_IN_QUERY = re.compile(r"([?&]token=)[^&\s\"']+")
"""A ``token=`` query parameter inside a logged URL."""

SERVER_LOGGERS = ("uvicorn.error", "uvicorn.access")
"""Loggers that print request paths with their query (uvicorn's WebSocket lines: the first)."""


class TokenRedactor(logging.Filter):
    """Rewrite ``?token=SECRET`` in a log record's message as ``?token=***``."""

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if "token=" in message:
            record.msg = TOKEN_IN_QUERY.sub(r"\1***", message)
            record.args = ()
        return True


def redact_tokens(logger_names: tuple[str, ...] = SERVER_LOGGERS) -> None:
    """Add a ``TokenRedactor`` to each of ``logger_names`` (once; calling again changes nothing)."""
    for name in logger_names:
        logger = logging.getLogger(name)
        if not any(isinstance(f, TokenRedactor) for f in logger.filters):
            logger.addFilter(TokenRedactor())
