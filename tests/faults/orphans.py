"""What a crash may leave in local storage, listed: temporaries, checkpoints of a finished training,
and model artifacts no stage output names. A clean store lists nothing."""

from __future__ import annotations

import json
from pathlib import Path


def orphans(home: Path) -> list[str]:
    root = home / "storage"
    found = [f"temporary {p}" for p in (root / ".tmp").glob("*")]
    found += [f"spool file {p}" for p in (home / "spool").rglob("*") if p.is_file()]
    found += [f"checkpoint {p}" for p in (root / "checkpoints").rglob("*") if p.is_file()]
    named: set[str] = set()
    for doc_path in (root / "models").rglob("models.json"):
        for doc in json.loads(doc_path.read_text())["models"].values():
            named.update((doc.get("artifacts") or {}).values())
    for p in (root / "models" / "artifacts").glob("*"):
        if str(p.relative_to(root)) not in named:
            found.append(f"unreferenced model artifact {p}")
    return found
