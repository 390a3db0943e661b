"""Paged lists: `?limit=N&after=ID`. A page holds at most `limit` rows (100 by default, 1,000 at most), so
no request's cost grows with the area; when more follow, a `Link: <…>; rel="next"` header names the next
page (RFC 8288), which `httpx.Response.links` and the CLI's client follow. `after` is the last row's id:
a keyset, so rows added meanwhile are neither skipped nor repeated."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Query, Request, Response

DEFAULT_LIMIT = 100
MAX_LIMIT = 1000


@dataclass(frozen=True, slots=True)
class Page:
    limit: int
    after: str | None

    def fetch(self) -> int:
        """Rows to read: one more than the page, which tells whether a next page exists."""
        return self.limit + 1

    def cut(self, rows: list, request: Request, response: Response) -> list:
        """The page's rows, with the Link header to the next page when there is one."""
        if len(rows) <= self.limit:
            return rows
        rows = rows[: self.limit]
        url = request.url.include_query_params(after=rows[-1].id, limit=self.limit)
        response.headers["Link"] = f'<{url}>; rel="next"'
        return rows


def _page(limit: Annotated[int, Query(ge=1, le=MAX_LIMIT, description="Rows per page")] = DEFAULT_LIMIT,
          after: Annotated[str | None, Query(max_length=64, description="The id of the previous page's last row")]
          = None) -> Page:
    return Page(limit, after)


PageDep = Annotated[Page, Depends(_page)]
