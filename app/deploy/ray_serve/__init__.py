"""The same application on Ray Serve: replicas that autoscale across a Ray cluster (and KubeRay on
Kubernetes), with no scheduler, load balancer or cluster manager of our own.

    python -m app serve --engine ray [--serve-config docker/ray/serve.yaml]  # local Ray if none runs
    serve run docker/ray/serve.yaml                                         # Serve's own CLI, same file
    kubectl apply -f docker/ray/rayservice.yaml                             # KubeRay (RayService)

Two deployments, one application (``import_path: app.deploy.ray_serve:build_app``):

* ``TeleWideIngress`` wraps, with ``@serve.ingress``, the app that :func:`app.main.create_app` builds:
  every route, schema, validation step and problem+json error is the single-machine code. Only its job
  runner differs: :class:`RayJobRunner` sends each job through a ``DeploymentHandle`` to
* ``TeleWideModel``, which loads the model store once per replica (:func:`app.inference.jobs.setup`)
  and runs :func:`app.inference.jobs.execute` per job, one at a time with ``max_ongoing_requests: 1``.

How the single-machine behaviour maps onto Serve:

* Backpressure: a replica takes ``max_ongoing_requests`` jobs; past that the handle in the ingress
  queues up to ``max_queued_requests`` and then raises ``BackPressureError``, which becomes
  :class:`~app.errors.Overloaded`, i.e. 503 + Retry-After as from the worker pool. The queue is per
  handle, so with N ingress replicas up to N x ``max_queued_requests`` jobs wait.
* Timeouts: a job carries a wall-clock deadline (``time.time()``: replicas may run on other hosts, whose
  monotonic clocks mean nothing here); past ``request_timeout_s`` the ingress cancels the call (a job
  still queued is then never run) and answers 504, and a replica skips a job that reaches it late.
* Crashes: inference is idempotent, so a job whose replica died is sent once more (Serve routes it to
  another replica, or to the replacement its health checks start); a job that kills that replica too is
  a poison input, answered :class:`~app.errors.PoisonInput` (500) and not sent again, as on the worker
  pool.
* Stopping (``python -m app serve --engine ray``, :func:`serve_forever`): the first SIGTERM or SIGINT,
  to the server or to its whole process group, drains the ingress (/readyz 503, new jobs 503 +
  Retry-After) while the requests in flight finish, for up to ``shutdown_grace_s``; then the
  applications go (and the local Ray instance with them, if this process started it) and the process
  exits 0. The same holds for a signal during the start: an ingress that already answers is drained
  as well (it may hold requests before every replica runs), one that does not is deleted. The local
  Ray instance is started with SIGTERM and SIGINT blocked, which its processes inherit, so a group
  signal stops only the server, which decides; they share its fate if it dies.
* Domain errors raised in a replica arrive as the same class (unwrapped from ``RayTaskError``), so a
  422 from the engine stays a 422 with the same detail.
* /readyz: ready while at least one model replica is RUNNING (one ingress serves many replicas; a
  replica being replaced or added must not take it out of a load balancer). ``workers`` lists the model
  replicas from ``serve.status()``; ``pid`` is null and ``restarts`` 0, since Serve replaces replicas
  itself and its public status does not count them (see ``serve status``). ``busy`` counts the jobs
  this ingress replica has in flight (running or in Serve's queue: the handle does not say which), and
  ``queue_depth`` is 0 with capacity -1 because the queue is Serve's, reported by Serve's own metrics
  (``ray_serve_deployment_queued_queries``).

Modules: ``replica`` (the model deployment), ``runner`` (the ingress's job runner), ``ingress`` (the
ingress deployment and :func:`build_app`), ``host`` (the server process: deploy, drain, stop) and
``status`` (Serve's status read by the runner and the host).
"""

from app.deploy.ray_serve.host import DEFAULT_CONFIG, deploy, read_config, serve_forever
from app.deploy.ray_serve.ingress import INGRESS_DEPLOYMENT, AppArgs, TeleWideIngress, build_app
from app.deploy.ray_serve.replica import MODEL_DEPLOYMENT, ReplicaOutcome, TeleWideModel
from app.deploy.ray_serve.runner import RayJobRunner, ray_runner

__all__ = ["DEFAULT_CONFIG", "INGRESS_DEPLOYMENT", "MODEL_DEPLOYMENT", "AppArgs", "RayJobRunner", "ReplicaOutcome",
           "TeleWideIngress", "TeleWideModel", "build_app", "deploy", "ray_runner", "read_config", "serve_forever"]
