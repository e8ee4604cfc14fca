"""The audit's fuzzing, as part of the suite (issue 12): schemathesis over the server's own OpenAPI document,
against a real uvicorn server with a real SQLite file, authenticated as a real coach (a bearer token), with a
small fixed budget (``THROWLAB_FUZZ_EXAMPLES`` examples per operation, 10 by default; derandomized, so a run is
repeatable). Every answer must pass :data:`fuzz_support.CHECK_NAMES`: no server error, and status code,
content type, headers and body as declared — the audit's 92 500s and its string-where-an-array-was-declared
422 bodies would fail here. bench/fuzz_api.py runs the same with a larger budget and reports its figures.
"""

from __future__ import annotations

import json
import os
from collections import Counter

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings

from . import fuzz_support

EXAMPLES = int(os.environ.get("THROWLAB_FUZZ_EXAMPLES", "10"))
TALLY: Counter = Counter()


@pytest.fixture(scope="module")
def fuzz_world(server, admin, bundles):
    return fuzz_support.seed_world(server, admin, bundles(250.0, 1, 97))


@pytest.fixture(scope="module")
def fuzz_schema(server, fuzz_world):
    s = schemathesis.openapi.from_url(server.url + "/openapi.json").exclude(
        path_regex=fuzz_support.EXCLUDED_PATH_REGEX)
    fuzz_support.use_known_ids(s, fuzz_world["ids"])
    return s


_CHECKS = [getattr(schemathesis.checks, name) for name in fuzz_support.CHECK_NAMES]


def test_every_operation_answers_as_declared(fuzz_schema, fuzz_world, server):
    """Each operation in turn (hypothesis over its strategy); every failure is collected, then reported."""
    failures: list[str] = []
    operations = [result.ok() for result in fuzz_schema.get_all_operations()]
    assert len(operations) >= 50
    TALLY["operations"] = len(operations)

    for op in operations:
        @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck), phases=[Phase.explicit, Phase.generate])
        @given(case=op.as_strategy())
        def run(case):
            response = case.call(base_url=server.url, headers={"Authorization": fuzz_world["token"]}, timeout=30)
            TALLY[f"{response.status_code // 100}xx"] += 1
            TALLY["requests"] += 1
            case.validate_response(response, checks=_CHECKS)

        try:
            run()
        except Exception as exc:  # a failed check (or several): keep going, report all at the end
            failures.append(f"{op.label}: {exc}"[:3000])
        fuzz_support.refresh(fuzz_world)
    assert not failures, "\n\n".join(failures)


def test_the_fuzzing_reached_the_routes(fuzz_world):
    """The budget did real work: answers other than 404 and 422, and never a 5xx."""
    report = os.environ.get("THROWLAB_FUZZ_REPORT")
    if report:
        with open(report, "w") as f:
            json.dump(dict(TALLY), f)
    assert TALLY["requests"] >= 3 * TALLY["operations"], TALLY
    assert TALLY["2xx"] >= 0.1 * TALLY["requests"], TALLY
    assert TALLY["5xx"] == 0, TALLY
