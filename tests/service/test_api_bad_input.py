"""Every case of the hostile-input catalogue gets its specific 4xx (through TestClient)."""

from __future__ import annotations

import pytest

from tests.service.bad_inputs import cases
from tests.service.svc_helpers import assert_error


@pytest.mark.parametrize("case", cases(), ids=lambda c: c.name)
def test_bad_input(client, case):
    r = client.post(case.path, **case.kwargs)
    error = assert_error(r, case.status, case.code, case.fragment)
    assert 400 <= r.status_code < 500
    assert "/etc/passwd" not in error["message"]  # file names are never echoed


def test_catalogue_is_large_enough():
    assert len(cases()) >= 20


def test_service_still_answers_after_the_catalogue(client, orientation_png):
    from tests.service.svc_helpers import upload

    assert client.get("/readyz").status_code == 200
    assert client.post("/reconstruct", **upload(orientation_png, strands=10)).status_code == 200
