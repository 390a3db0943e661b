"""`GET /metrics`: the Prometheus exposition (api/prometheus.py), for admin keys: queue depths and job
outcomes describe the whole fleet's traffic."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from api.deps import PrincipalDep
from api.prometheus import render

router = APIRouter(tags=["operations"])


@router.get("/metrics", response_class=Response,
            responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text exposition"}})
async def metrics(principal: PrincipalDep) -> Response:
    principal.require("admin")
    body, content_type = await run_in_threadpool(render)
    return Response(body, media_type=content_type)
