"""The seeded tiny runs of all 8 classes: every way of running the phases gives the same parameters, and on a machine
of the recorded kind the very parameters recorded before the code was last restructured (``tests/fingerprints.json``,
made by ``python tests/fingerprint.py``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fingerprint import ROUTES, fingerprints

RECORD = Path(__file__).parent / "fingerprints.json"


@pytest.fixture(scope="module")
def made() -> dict:
    return fingerprints()


def test_every_route_gives_the_same_parameters(made: dict) -> None:
    for key, routes in made["runs"].items():
        assert len({routes[route]["online"] for route in ROUTES}) == 1, key
        assert routes["methods"] == routes["sliced"], key


def test_parameters_match_the_record(made: dict) -> None:
    record = json.loads(RECORD.read_text())
    if made["machine"] != record["machine"]:
        pytest.skip(
            f"the record was made on {record['machine']}, this is {made['machine']}: floats may round differently"
        )
    assert made["runs"] == record["runs"]
