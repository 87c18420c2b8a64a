"""Other hosts for the same application: :mod:`app.deploy.ray_serve` (Ray Serve, KubeRay)."""
