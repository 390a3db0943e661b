"""Publish a directory of import results all at once, so readers never see half an area."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def staged_directory(target: Path) -> Iterator[Path]:
    """Yield an empty sibling directory of `target`; on clean exit it replaces `target`.

    A re-import replaces the whole directory rather than merging into it: an area's logs must all be in
    the frame of one reference scenario, and which scenario that is depends on the files imported.
    On an exception the staged directory is removed and `target` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-", dir=target.parent))
    try:
        yield stage
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            # Rename is atomic per call; the old directory moves aside first because rename onto a
            # non-empty directory fails. Between the two renames the target is briefly absent.
            os.replace(target, old / target.name)
            try:
                os.replace(stage, target)
            except OSError:
                os.replace(old / target.name, target)
                raise
            finally:
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(stage, target)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
