"""The hosts of the same application: :mod:`app.deploy.local` (uvicorn and the worker pool on one
machine) and :mod:`app.deploy.ray_serve` (Ray Serve, KubeRay)."""
