"""Property-based requests against the OpenAPI document (schemathesis): every operation, with
generated path parameters, queries and bodies, an admin key (which may call everything), through the
real app and database. No response may be a server error. Bounded per operation so it runs in CI."""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings

from api.app import app
from tests.api.conftest import auth

EXAMPLES_PER_OPERATION = 12
# A tus PATCH body is raw bytes, as an octet-stream one is.
schemathesis.serializer.alias("application/offset+octet-stream", "application/octet-stream")
# The environment (an embedded home per test run) is set by tests/conftest.py before this import.
schema = schemathesis.openapi.from_asgi("/openapi.json", app)


@schema.parametrize()
@settings(max_examples=EXAMPLES_PER_OPERATION, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_no_operation_answers_with_a_server_error(case, app_client, keys, areas):
    # The key is the admin's, whatever the generator drew for the auth headers the operations declare:
    # random keys would be failed logins, which the API rate-limits per address.
    case.headers = {k: v for k, v in (case.headers or {}).items() if k.lower() not in ("authorization", "x-api-key")}
    response = case.call(headers=auth(keys["admin"]))
    assert response.status_code < 500, (case.method, case.formatted_path, case.path_parameters, case.query,
                                        response.status_code, response.text[:300])


NON_FINITE = ("NaN", "Infinity", "-Infinity", "1e400", "1" + "0" * 400)


def _numeric_fields(schema: dict, components: dict) -> list[str]:
    """Top-level properties of a request body schema that take a number (directly, in a union, or as
    the items of an array at any depth): where a non-finite literal can be put."""
    def resolve(s: dict) -> dict:
        while "$ref" in s:
            s = components[s["$ref"].rsplit("/", 1)[-1]]
        return s

    def numeric(s: dict) -> bool:
        s = resolve(s)
        if s.get("type") in ("number", "integer"):
            return True
        if s.get("type") == "array":
            items = s.get("items") or s.get("prefixItems") or {}
            return any(numeric(i) for i in (items if isinstance(items, list) else [items]))
        return any(numeric(a) for a in s.get("anyOf", []) + s.get("oneOf", []))

    return [name for name, prop in resolve(schema).get("properties", {}).items() if numeric(prop)]


def _nest(s: dict, components: dict, token: str) -> str:
    """The literal in the shape of the property: a number, or arrays of it as deep as the schema's."""
    while "$ref" in s:
        s = components[s["$ref"].rsplit("/", 1)[-1]]
    for alt in s.get("anyOf", []):
        if alt.get("type") != "null":
            return _nest(alt, components, token)
    if s.get("type") == "array":
        items = s.get("items") or s.get("prefixItems") or {}
        inner = items[0] if isinstance(items, list) else items
        return "[" + ", ".join([_nest(inner, components, token)] * max(3, s.get("minItems", 1))) + "]"
    return token


def test_non_finite_and_overflowing_numbers_are_refused_without_a_server_error(app_client, keys, areas):
    # The JSON parser accepts NaN, Infinity and 1e400 (a float overflow); every number a body takes
    # must answer 422, never 500.
    doc = app.openapi()
    components = doc.get("components", {}).get("schemas", {})
    tried = 0
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            body = (op.get("requestBody") or {}).get("content", {}).get("application/json", {}).get("schema")
            if not body:
                continue
            url = path.replace("{area}", "alpha").replace("{bundle_id}", "x").replace("{job_id}", "x")
            url = url.replace("{key_id}", "x").replace("{log_id}", "x")
            props = (components[body["$ref"].rsplit("/", 1)[-1]] if "$ref" in body else body).get("properties", {})
            for field in _numeric_fields(body, components):
                for token in NON_FINITE:
                    raw = f'{{"{field}": {_nest(props[field], components, token)}}}'
                    r = app_client.request(method.upper(), url, content=raw,
                                           headers={**auth(keys["admin"]), "Content-Type": "application/json"})
                    tried += 1
                    assert r.status_code < 500, (method, url, raw[:80], r.status_code, r.text[:300])
                    assert r.status_code in (404, 409, 422), (method, url, raw[:80], r.status_code, r.text[:300])
    assert tried >= 10  # areas' origin and geofence, jobs' eval_fraction, ...
