"""Parsing of camera-source URLs: ``scheme://TARGETS?key=value&...``.

``TARGETS`` is everything between ``scheme://`` and ``?`` (e.g. ``0,1`` or ``/data/pairs``), kept
verbatim; the query holds the options. Each backend declares the options it knows and reads them
typed through ``SourceUrl``; a malformed URL or an unknown or bad option raises ``ValueError``.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from urllib.parse import parse_qsl, unquote

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]*)://(.*)$", re.DOTALL)
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


@dataclass(frozen=True)
class SourceUrl:
    """A split camera-source URL.

    Attributes:
        url: the URL as given.
        scheme: lower-case scheme, e.g. ``"v4l2"``.
        targets: the part between ``://`` and ``?``, as given (percent-encoded).
        options: the query as a dict (a key given twice is an error).
    """

    url: str
    scheme: str
    targets: str
    options: dict[str, str]

    @classmethod
    def parse(cls, url: str) -> SourceUrl:
        """Split ``url``; raises ``ValueError`` if it has no ``scheme://`` or a bad query."""
        if not isinstance(url, str):
            raise ValueError(f"a camera source URL must be a string, got {type(url).__name__}")
        match = _SCHEME.match(url.strip())
        if match is None:
            raise ValueError(f"malformed camera source URL {url!r}: expected scheme://...")
        scheme, rest = match.group(1).lower(), match.group(2)
        targets, _, query = rest.partition("?")
        options: dict[str, str] = {}
        try:
            pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
        except ValueError as exc:
            raise ValueError(f"malformed query in camera source URL {url!r}: {exc}") from None
        for key, value in pairs:
            if key in options:
                raise ValueError(f"option {key!r} given twice in {url!r}")
            options[key] = value
        return cls(url, scheme, targets, options)

    def split_targets(self, count: int, *, what: str) -> list[str]:
        """The comma-separated targets, exactly ``count`` of them, none empty.

        Args:
            count: how many are expected (2 for a stereo pair).
            what: what the targets are, plural, for the message (e.g. ``"device paths"``).
        """
        items = [unquote(item.strip()) for item in self.targets.split(",")]
        if len(items) != count or not all(items):
            raise ValueError(
                f"{self.url!r}: expected {count} comma-separated {what} after "
                f"{self.scheme}://, got {self.targets!r}"
            )
        return items

    def single_target(self, *, what: str) -> str:
        """The whole target part, percent-decoded; ``ValueError`` if it is empty."""
        target = unquote(self.targets.strip())
        if not target:
            raise ValueError(f"{self.url!r}: expected a {what} after {self.scheme}://")
        return target

    def check_options(self, known: Iterable[str]) -> None:
        """Raise ``ValueError`` if an option is not one of ``known``."""
        known = sorted(known)
        unknown = sorted(set(self.options) - set(known))
        if unknown:
            raise ValueError(
                f"{self.url!r}: unknown option(s) {', '.join(unknown)} for {self.scheme}:// "
                f"(known: {', '.join(known) or 'none'})"
            )

    def get_str(self, key: str, default: str | None = None) -> str | None:
        """The option as a string, or ``default``."""
        return self.options.get(key, default)

    def get_choice(self, key: str, choices: Iterable[str], default: str) -> str:
        """The option, which must be one of ``choices``."""
        choices = list(choices)
        value = self.options.get(key, default)
        if value not in choices:
            raise ValueError(f"{self.url!r}: option {key}={value!r} must be one of {choices}")
        return value

    def get_float(self, key: str, default: float, *, minimum: float | None = None) -> float:
        """The option as a float (``>= minimum`` when given), or ``default``."""
        if key not in self.options:
            return default
        try:
            value = float(self.options[key])
        except ValueError:
            raise ValueError(f"{self.url!r}: option {key} must be a number") from None
        if value != value or (minimum is not None and value < minimum):
            raise ValueError(f"{self.url!r}: option {key}={value} must be >= {minimum}")
        return value

    def get_int(self, key: str, default: int, *, minimum: int | None = None) -> int:
        """The option as an int (``>= minimum`` when given), or ``default``."""
        if key not in self.options:
            return default
        try:
            value = int(self.options[key])
        except ValueError:
            raise ValueError(f"{self.url!r}: option {key} must be an integer") from None
        if minimum is not None and value < minimum:
            raise ValueError(f"{self.url!r}: option {key}={value} must be >= {minimum}")
        return value

    def get_bool(self, key: str, default: bool) -> bool:
        """The option as a flag (1/0, true/false, yes/no, on/off), or ``default``."""
        if key not in self.options:
            return default
        value = self.options[key].lower()
        if value in _TRUE:
            return True
        if value in _FALSE:
            return False
        raise ValueError(f"{self.url!r}: option {key} must be 1 or 0, got {value!r}")
