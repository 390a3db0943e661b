"""Key rotation as operators run it: `fleetcast rotate-signing-key` appends a record signed by the old
key; a vehicle that trusts only the old key follows the chain of records to the newest key, and a
record no trusted key signed is ignored."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from api.cli.install import follow_rotations
from api.cli.main import app
from core.bundles.signing import SigningKey


class _Records:
    """The one server call follow_rotations makes, answered from a list: GET /v1/signing-keys/rotations."""

    def __init__(self, records: list[dict]) -> None:
        self.records = records

    def get(self, path: str) -> list[dict]:
        assert path == "/v1/signing-keys/rotations"
        return self.records


def test_rotations_written_by_the_cli_are_followed_from_the_old_key(tmp_path):
    keys = [SigningKey.generate() for _ in range(3)]
    pems = []
    for i, k in enumerate(keys):
        pems.append(tmp_path / f"k{i}.pem")
        pems[-1].write_bytes(k.private_pem())
    records = tmp_path / "rotations.json"
    runner = CliRunner()
    for old, new in ((pems[0], pems[1]), (pems[1], pems[2])):
        result = runner.invoke(app, ["rotate-signing-key", "--old", str(old), "--new", str(new),
                                     "--records", str(records)])
        assert result.exit_code == 0, result.output
    chain = json.loads(records.read_text())
    forged = SigningKey.generate().rotate_to(SigningKey.generate())
    vehicle = tmp_path / "vehicle"
    vehicle.mkdir()
    trusted = follow_rotations(_Records([forged, *reversed(chain)]), [keys[0].trusted], vehicle)
    # Only the newest key is trusted now: a rotated-out key (leaked or not) signs nothing more.
    assert [k.key_id for k in trusted] == [keys[2].key_id]
    # The vehicle remembers what it learned: a server that no longer serves the records changes nothing.
    assert [k.key_id for k in follow_rotations(_Records([]), [keys[0].trusted], vehicle)] == [keys[2].key_id]
    # A vehicle provisioned with an unrelated key learns nothing from the records.
    stranger = SigningKey.generate().trusted
    assert follow_rotations(_Records(chain), [stranger]) == [stranger]
