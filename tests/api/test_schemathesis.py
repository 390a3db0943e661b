"""Property-based requests against the OpenAPI document (schemathesis): every operation, with
generated path parameters, queries and bodies, an admin key (which may call everything), through the
real app and database. No response may be a server error. Bounded per operation so it runs in CI."""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings

from api.app import app
from tests.api.conftest import auth

EXAMPLES_PER_OPERATION = 12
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
