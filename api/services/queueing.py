"""Queueing an upload's validation: a broker failure leaves the stored upload `received`, and the
client is told to upload the same file again, which queues it again."""

from __future__ import annotations

from collections.abc import Callable

from api.errors import ApiError


def enqueue_validation(enqueue: Callable[[str], None], what: str, ident: str) -> None:
    try:
        enqueue(ident)
    except Exception as e:  # any broker failure: the row stays `received`, and a re-upload retries
        raise ApiError(503, "broker_unavailable", f"{what} {ident} is stored but its validation could not be "
                       f"queued ({type(e).__name__}); upload the same file again to retry") from e
