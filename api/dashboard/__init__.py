"""The operator dashboard, served by the API under /dashboard (api/dashboard/install.py mounts it)."""
