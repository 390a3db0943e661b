"""The `fleetcast` console script."""

from __future__ import annotations

from pathlib import Path

import typer

from api.cli import client_cmds, demo, resource_cmds, server

app = typer.Typer(help="Fleetcast: prediction training-as-a-service for autonomous-driving fleets.",
                  no_args_is_help=True, pretty_exceptions_show_locals=False)
import_app = typer.Typer(help="Turn public datasets into logs and maps that follow the contracts.",
                         no_args_is_help=True)

app.command()(server.serve)
app.command()(server.worker)
app.command()(server.migrate)
app.command()(server.sweep)
app.add_typer(server.keys_app, name="keys")
app.add_typer(resource_cmds.areas_app, name="areas")
app.add_typer(resource_cmds.maps_app, name="maps")
app.add_typer(resource_cmds.logs_app, name="logs")
app.command()(client_cmds.upload)
app.add_typer(resource_cmds.jobs_app, name="jobs")
app.command()(client_cmds.status)
app.command()(client_cmds.pull)
app.command("signing-keys")(client_cmds.signing_keys)
app.command("new-signing-key")(client_cmds.new_signing_key)
app.command("rotate-signing-key")(client_cmds.rotate_signing_key)


@app.command("replay")
def _replay(bundle: Path = typer.Argument(..., help="A bundle archive (as pulled)"),
            log: Path = typer.Argument(..., help="A drive log (MCAP)"),
            out: Path = typer.Option(..., "--out", help="Where to write the predictions (MCAP)"),
            as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON")) -> None:
    """Replay a log through a bundle on the onboard runtime; write its predictions; print the metrics."""
    from api.cli.replay import replay_command  # onnxruntime and the runtime load only for this verb

    replay_command(bundle, log, out, as_json)


@app.command("export-scene")
def _export_scene(log: Path = typer.Argument(..., exists=True, dir_okay=False, help="A drive log (MCAP)"),
                  out: Path = typer.Option(..., "--out", help="Where to write the scene (MCAP)"),
                  map_file: Path | None = typer.Option(None, "--map", exists=True, dir_okay=False,
                                                       help="The area's map, in any format maps put takes")) -> None:
    """A plain log as Foxglove scene channels: lanes, obstacles with history, and ground truth."""
    from api.cli.foxglove_scene import export_scene  # the Foxglove SDK loads only for this verb

    export_scene(log, out, map_file)


app.command()(client_cmds.report)
app.command()(demo.demo)
app.add_typer(import_app, name="import")


@import_app.command("commonroad")
def import_commonroad(
    files: list[Path] = typer.Argument(..., exists=True, dir_okay=False, help="CommonRoad 2020a XML(.gz) files"),
    out: Path = typer.Option(..., "--out", help="Output directory"),
    encoding: str = typer.Option("json", help="Message encoding of the logs: json or protobuf"),
    tile_as: str | None = typer.Option(None, "--tile-as", help="One area of this name instead, its map holding "
                                       "every map id as a section side by side (disjoint road sections)"),
) -> None:
    """Scenarios → one area map per map id (aligned to one frame) plus one log per scenario."""
    from core.importers.commonroad_scenarios import import_commonroad as run

    for area in run(sorted(files), out, encoding=encoding, tiled_area=tile_as):
        separate = [g for g in area.overlap_groups if len(g) == 1]
        typer.echo(f"{area.map_id}: map {area.map_path}, {len(area.scenarios)} logs in {area.directory / 'logs'}")
        typer.echo(f"  {len(area.overlap_groups)} overlap groups ({len(separate)} scenarios share no vehicle with "
                   f"another); hold out whole groups: {area.overlap_groups_path}")


@import_app.command("eth-ucy")
def import_eth_ucy(
    files: list[Path] = typer.Argument(..., exists=True, dir_okay=False, help="ETH/UCY scene text files"),
    out: Path = typer.Option(..., "--out", help="Output directory"),
    encoding: str = typer.Option("json", help="Message encoding of the logs: json or protobuf"),
) -> None:
    """Pedestrian scenes (frame, id, x, y at 2.5 Hz) → one drive log per scene, resampled to 0.1 s."""
    from core.importers.eth_ucy import import_eth_ucy as run

    for scene in run(sorted(files), out, encoding=encoding):
        typer.echo(f"{scene.scene}: {scene.log_path} ({scene.n_tracks} pedestrians, {scene.n_frames} frames)")


@import_app.command("interaction")
def import_interaction(
    tracks: list[Path] = typer.Argument(..., exists=True, dir_okay=False,
                                        help="vehicle_tracks_NNN.csv files (each recording's pedestrian_tracks_NNN.csv "
                                             "beside it is read too)"),
    map_file: Path = typer.Option(..., "--map", exists=True, dir_okay=False, help="The location's Lanelet2 .osm"),
    out: Path = typer.Option(..., "--out", help="Output directory"),
    encoding: str = typer.Option("json", help="Message encoding of the logs: json or protobuf"),
) -> None:
    """INTERACTION recordings → one log per recording plus the location's map as Fleetcast JSON."""
    from core.importers.interaction import import_interaction as run

    done = run(tracks, map_file, out, encoding=encoding)
    report = done.map_report
    typer.echo(f"{done.location}: map {done.map_path} ({report.counts['repaired']} repaired, "
               f"{report.counts['skipped']} skipped)")
    for e in report.repaired:
        typer.echo(f"  repaired {e['element']} {e['id']}: {e['repair']}")
    for e in report.skipped:
        typer.echo(f"  skipped {e['element']} {e['id']}: {e['reason']}")
    for path in done.logs:
        typer.echo(f"  {path} ({done.obstacles[path.name]} agents)")


@import_app.command("argoverse2")
def import_argoverse2(
    scenarios: list[Path] = typer.Argument(
        ..., exists=True, file_okay=False,
        help="Scenario directories (scenario_<id>.parquet + log_map_archive_<id>.json)"),
    out: Path = typer.Option(..., "--out", help="Output directory: one area (map.json, logs/) per city"),
    encoding: str = typer.Option("json", help="Message encoding of the logs: json or protobuf"),
) -> None:
    """Argoverse 2 motion-forecasting scenarios → one log per scenario, one merged map per city."""
    from core.importers.argoverse2 import import_argoverse2 as run

    for city in run(scenarios, out, encoding=encoding):
        c = city.report.counts
        typer.echo(f"{city.city}: map {city.map_path} ({c['repaired']} repaired, {c['skipped']} skipped), "
                   f"{len(city.logs)} logs in {city.map_path.parent / 'logs'}")
        for e in city.report.skipped:
            typer.echo(f"  skipped {e['element']} {e['id']}: {e['reason']}")


def main() -> None:
    """Entry point: domain and connection errors end with one readable line, not a traceback."""
    import sys

    import httpx

    from core.errors import FleetcastError

    try:
        app()
    except FleetcastError as e:
        typer.secho(f"error: {e}", fg="red", err=True)
        sys.exit(1)
    except httpx.ConnectError as e:
        typer.secho(f"error: cannot reach the Fleetcast server ({e}); is `fleetcast serve` running and "
                    "FLEETCAST_URL right?", fg="red", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
