"""MCAP decode speed: read_log against bare `mcap` iteration over the same file, JSON and protobuf.

    .venv/bin/python bench/decode.py [--duration-s 300] [--vehicles 20] [--pedestrians 6] [--no-ego]
                                     [--repeat 7] [--no-revision-1]

Builds one simulated drive log (core.sim.simulate: obstacles at 10 Hz, and unless --no-ego the ego's
poses and an 8 s plan of 81 points every 100 ms), writes it with core.logs.writer.write_log in both
encodings — protobuf in the current schema revision (obstacles and plan points as packed columns) and,
unless --no-revision-1, also in revision 1 (a message per obstacle and per point, as older logs are)
— and times on each file, best of --repeat runs taken in turn so that load on the machine hits all
alike:

- bare: `mcap.reader.make_reader(f, decoder_factories=[json, protobuf]).iter_decoded_messages()` over
  every message. Payloads are decoded, nothing more: json.loads for json channels, and for protobuf
  channels mcap_protobuf's DecoderFactory, i.e. ParseFromString into the class built from the file's
  embedded FileDescriptorSet. make_reader picks the SeekingReader for a file (summary index, no CRC
  checks): the least work that yields every decoded message.
- read_log: core.logs.reader.read_log: one linear pass with every CRC checked, every message validated
  against the contract, a DriveLog returned (frames and plans backed by arrays, core.logs.columnar).
- reference: the reference pass alone (core.logs.reader.read_reference), which is what read_log was
  before the fast pass: per-message fastjsonschema / upb, dataclasses, core.logs.validate.
- read_log + tracks: the pipeline's decode step (read_log, then core.logs.tracks.tracks_from_log).
- read_log + objects: read_log, then every frame's obstacles and every plan's points built as the
  contract's dataclasses (what a caller pays who walks the whole log object by object).

Prints the machine (platform, CPU model from /proc/cpuinfo, versions) and the ratios to bare.
Figures go to docs/benchmarks.md with the machine they ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import google.protobuf
import mcap
import numpy as np
from machine import cpu_model
from mcap.decoder import DecoderFactory
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from core.logs.reader import read_log, read_reference
from core.logs.tracks import tracks_from_log
from core.logs.writer import Encoding, ProtobufRevision, write_log
from core.sim import simulate


class JsonDecoderFactory(DecoderFactory):
    """mcap ships no JSON decoder; this is the bare one: json.loads, no schema."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def bare(path: Path) -> int:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[JsonDecoderFactory(), ProtobufDecoderFactory()])
        return sum(1 for _ in reader.iter_decoded_messages())


def read_with_tracks(path: Path) -> Any:
    return tracks_from_log(read_log(path))


def read_with_objects(path: Path) -> int:
    log = read_log(path)
    return sum(len(f.obstacles) for f in log.frames) + sum(len(p.points) for p in log.plans)


CASES: dict[str, Callable[[Path], Any]] = {
    "bare": bare,
    "read_log": read_log,
    "reference": read_reference,
    "read_log + tracks": read_with_tracks,
    "read_log + objects": read_with_objects,
}


def best_times(path: Path, repeat: int) -> dict[str, float]:
    best = dict.fromkeys(CASES, float("inf"))
    for case in CASES.values():  # warm-up: imports, compiled schemas, file cache
        case(path)
    for _ in range(repeat):
        for name, case in CASES.items():
            start = time.perf_counter()
            case(path)
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=300.0)
    parser.add_argument("--vehicles", type=int, default=20)
    parser.add_argument("--pedestrians", type=int, default=6)
    parser.add_argument("--no-ego", action="store_true", help="obstacles only: no poses, no plans")
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--no-revision-1", action="store_true", help="skip the protobuf revision 1 file")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    log = simulate(args.seed, duration_s=args.duration_s, n_vehicles=args.vehicles, n_pedestrians=args.pedestrians)
    if args.no_ego:
        log.ego_poses, log.plans = [], []
    obstacles = sum(len(f.obstacles) for f in log.frames)
    points = sum(len(p.points) for p in log.plans)
    print(f"machine: {platform.platform()}; {cpu_model()}, {os.cpu_count()} logical CPUs; "
          f"python {platform.python_version()}, numpy {np.__version__}, mcap {mcap.__version__}, "
          f"protobuf {google.protobuf.__version__}")
    print(f"log: {args.duration_s:g} s simulated (seed {args.seed}, {args.vehicles} vehicles, "
          f"{args.pedestrians} pedestrians): {len(log.frames)} frames, {obstacles} obstacle samples, "
          f"{len(log.ego_poses)} poses, {len(log.plans)} plans with {points} points; best of {args.repeat}")
    files: list[tuple[str, Encoding, ProtobufRevision]] = [("json", "json", 2), ("protobuf", "protobuf", 2)]
    if not args.no_revision_1:
        files.append(("protobuf, schema revision 1", "protobuf", 1))
    with tempfile.TemporaryDirectory() as tmp:
        for n, (label, encoding, revision) in enumerate(files):
            path = Path(tmp) / f"drive-{n}.mcap"
            write_log(path, log, encoding=encoding, protobuf_revision=revision)
            times = best_times(path, args.repeat)
            print(f"\n{label} ({path.stat().st_size / 2**20:.1f} MiB)")
            for name, seconds in times.items():
                print(f"  {name:<20} {seconds * 1000:8.1f} ms  {seconds / times['bare']:5.2f}x bare")


if __name__ == "__main__":
    main()
