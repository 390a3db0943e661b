"""Read one corpus input in this process, under an address-space cap, and print what happened as JSON:
the exception's kind and message, the peak resident memory and the time it took. Run as a subprocess
by tests/corpus/test_corpus.py, so that a runaway allocation kills the probe, not the test run."""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

ADDRESS_SPACE_BYTES = 3 << 30  # what the probe may map in all: Python and its libraries take about 1 GiB


def main(kind: str, path: str) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES))
    from core.errors import FleetcastError
    from core.logs.reader import read_log
    from core.maps.io import load_map

    start = time.perf_counter()
    outcome: dict = {}
    try:
        if kind == "log":
            read_log(path)
        else:
            load_map(Path(path).read_bytes())
        outcome = {"outcome": "accepted"}
    except FleetcastError as e:
        outcome = {"outcome": "rejected", "error": type(e).__name__, "message": str(e)}
    except MemoryError:
        outcome = {"outcome": "out of memory"}
    except Exception as e:  # noqa: BLE001 - anything else is a finding, reported as such
        outcome = {"outcome": "crashed", "error": type(e).__name__, "message": str(e)[:500]}
    outcome["seconds"] = round(time.perf_counter() - start, 3)
    outcome["peak_rss_mib"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    print(json.dumps(outcome))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
