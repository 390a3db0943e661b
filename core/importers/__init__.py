"""Importers that turn public data sets into Fleetcast areas (lane graph + drive logs)."""

from core.importers.commonroad_scenarios import ImportedArea, ImportedScenario, import_commonroad

__all__ = ["ImportedArea", "ImportedScenario", "import_commonroad"]
