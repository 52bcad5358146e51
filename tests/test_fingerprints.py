"""The seeded tiny runs of all 8 classes: every way of running the phases gives the same parameters, and on a machine
of a recorded kind the very parameters recorded before the code was last restructured (``tests/fingerprints.json``:
one record per kind of machine, each made by ``python tests/fingerprint.py`` from the code before the change)."""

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
    records = json.loads(RECORD.read_text())
    same_kind = [record for record in records if record["machine"] == made["machine"]]
    if not same_kind:
        kinds = [record["machine"] for record in records]
        pytest.skip(f"the records were made on {kinds}, this is {made['machine']}: floats may round differently")
    assert made["runs"] == same_kind[0]["runs"]
