"""The digest that names cached results after the settings that produced them."""

from __future__ import annotations

import hashlib
import json


def settings_digest(obj, length: int | None = None) -> str:
    """Hex SHA-1 of ``obj`` as canonical JSON (keys sorted, anything not JSON by its ``str``),
    cut to ``length`` characters when given. Equal settings give equal digests across runs and
    machines, so a digest in a file name keys a cache."""
    digest = hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()
    return digest if length is None else digest[:length]
