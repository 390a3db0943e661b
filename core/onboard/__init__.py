"""The vehicle-side runtime: what a bundle runs on (docs/onboard.md). Its dependencies are numpy, opencv,
shapely and onnxruntime; importing it never pulls in torch, FastAPI, Celery or SQLAlchemy
(tests/core/onboard/test_isolation.py)."""
