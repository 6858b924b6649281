"""Keeping credentials out of logs, records and caches.

:func:`scrub` replaces credential-looking strings in any text the project writes (error
messages, tracebacks, a model's reply that echoed a request header); the one scrubber of
the project. :func:`is_secret_param` tells credential parameter names apart from
sampling parameters.
"""

from __future__ import annotations

import os
import re

_SECRET_ENV = re.compile(r"(KEY|TOKEN|SECRET|PASSWORD|CREDENTIAL)", re.I)
_SECRET_PATTERNS = (
    re.compile(r"\b(sk|rk|pk)-[A-Za-z0-9_\-]{12,}"),
    re.compile(r"\bAIza[0-9A-Za-z_\-]{20,}"),
    re.compile(r"(?i)(bearer\s+)[A-Za-z0-9._~+/\-]{8,}=*"),
    re.compile(r"(?i)((api[_-]?key|token|secret|password)[\"']?\s*[=:]\s*)['\"]?[^\s'\",}]{8,}"),
    re.compile(r"(://)[^/\s:@]+:[^/\s@]+(?=@)"),  # user:password@ in a URL
)
_SECRET_WORDS = ("key", "token", "secret", "auth", "password", "credential", "header")


def scrub(text: str) -> str:
    """``text`` with credential-looking strings and the values of secret-named environment
    variables (``*KEY*``, ``*TOKEN*``, ... of 8 characters or more) replaced."""
    for name, value in os.environ.items():
        if value and len(value) >= 8 and _SECRET_ENV.search(name) and value in text:
            text = text.replace(value, f"<{name}>")
    for pat in _SECRET_PATTERNS:
        text = pat.sub(lambda m: (m.group(1) if m.lastindex else "") + "<redacted>", text)
    return text


def is_secret_param(name: str) -> bool:
    """Whether a parameter name looks like a credential (never cached, never logged)."""
    n = name.lower()
    if n.endswith("_tokens"):  # max_tokens, max_completion_tokens: sampling limits
        return False
    return any(w in n for w in _SECRET_WORDS) or n in ("api_base", "base_url")
