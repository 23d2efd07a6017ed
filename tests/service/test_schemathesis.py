"""Schemathesis against the live app's OpenAPI (issue 14): generated requests to every
operation, a fixed example budget so CI stays within minutes; no server error (5xx other
than the documented 503/504), every answer's status, content type and body as documented.

HAIRNET_SCHEMATHESIS_EXAMPLES sets the budget per operation (default 25).
"""

from __future__ import annotations

import os

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import (  # noqa: E402
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from tests.harness import InProcessServer  # noqa: E402

EXAMPLES = int(os.environ.get("HAIRNET_SCHEMATHESIS_EXAMPLES", "25"))


@pytest.fixture(scope="module")
def live_schema(make_settings):
    with InProcessServer(make_settings(max_strands=2000, request_timeout_s=30)) as server:
        yield schemathesis.openapi.from_url(server.url + "/openapi.json")


CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


def test_api_conforms_to_its_openapi(live_schema):
    """Each operation in turn (schemathesis's own pytest plugin does not load on this
    pytest): `EXAMPLES` generated cases, every check on every answer."""
    problems = {}
    operations = 0
    calls = [0]
    for result in live_schema.get_all_operations():
        operation = result.ok()
        operations += 1

        @given(case=operation.as_strategy())
        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            derandomize=True,  # the same examples every run: CI failures reproduce
            suppress_health_check=list(HealthCheck),
            database=None,
        )
        def run(case):
            calls[0] += 1
            case.call_and_validate(checks=CHECKS, timeout=60)

        try:
            run()
        except Exception as e:  # a failing check: collect, go on with the others
            problems[operation.label] = f"{type(e).__name__}: {str(e)[:2000]}"
    assert operations >= 6
    print(f"schemathesis: {operations} operations, {calls[0]} generated requests")
    assert calls[0] >= operations * min(EXAMPLES, 5)
    assert not problems, "\n\n".join(f"{k}\n{v}" for k, v in problems.items())
