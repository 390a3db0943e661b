"""The service's bundle signing key: from the settings (a secret or a file), or generated on first start.

Generation is race-free: the API and the embedded worker may both start first, so the key is written
to a temporary file and published with a hard link, which fails if the other process got there first;
the loser then loads the winner's key. The file is readable by its owner only.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from core.bundles.signing import SigningKey
from core.errors import BundleError
from storage.settings import Settings, get_settings
from storage.temp_files import create_secret_once


def rotation_records(settings: Settings | None = None) -> list[dict]:
    """The key rotation records vehicles may need, oldest first (none without a rotations file)."""
    settings = settings or get_settings()
    path = settings.signing_key_rotations_file
    if path is None or not Path(path).exists():
        return []
    records = json.loads(Path(path).read_text())
    return records if isinstance(records, list) else [records]


def signing_key(settings: Settings | None = None) -> SigningKey:
    settings = settings or get_settings()
    if settings.signing_key_pem is not None:
        return _from_pem(settings.signing_key_pem.get_secret_value().encode())
    path = Path(settings.signing_key_file)
    # Only the embedded default is generated on first start. A path set explicitly (a deployment's
    # secret) that is missing is an error: a worker signing with a key of its own would make bundles
    # every vehicle refuses.
    if not path.exists() and path.resolve() != (settings.home_dir / "signing-key.pem").resolve():
        raise BundleError("the configured signing key file does not exist", path=str(path))
    return _from_file(path)


@lru_cache(maxsize=4)
def _from_pem(pem: bytes) -> SigningKey:
    return SigningKey.from_pem(pem)


@lru_cache(maxsize=4)
def _from_file(path: Path) -> SigningKey:
    return SigningKey.from_pem(create_secret_once(path, lambda: SigningKey.generate().private_pem()))
