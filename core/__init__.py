"""Fleetcast domain library: logs, maps, annotation, models, evaluation and bundles.

Pure domain logic. It imports neither FastAPI, Celery nor SQLAlchemy so that it runs on a vehicle,
in a notebook and inside workers alike.
"""

__version__ = "0.1.0"
