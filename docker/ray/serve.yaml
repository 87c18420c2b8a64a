# Ray Serve config of the tele-wide depth service: the same FastAPI app as `python -m app serve`, with
# inference in autoscaling model replicas (app/deploy/ray_serve/__init__.py explains the mapping).
#
#   python -m app serve --engine ray            # this file; starts a local Ray instance if none runs
#   serve run docker/ray/serve.yaml             # Serve's own CLI
#   docker/ray/rayservice.yaml                  # KubeRay: the same config, inline (keep them equal;
#                                               # tests/deploy/test_ray_serve.py checks that they are)
#
# Sizes are for CPU replicas; docs/scaling.md turns measured throughput into replica counts.
proxy_location: EveryNode
http_options:
  host: 0.0.0.0
  port: 8000
applications:
  - name: tele-wide
    route_prefix: /
    import_path: app.deploy.ray_serve:build_app
    args:
      # Settings fields (app/settings.py) for both deployments, e.g. model_store, request_timeout_s,
      # max_pixels, default_mode. TW_* environment variables work too; these win over them.
      # Not the secrets (admin_token, api_keys): Serve shows this config (serve config, the dashboard);
      # give TW_ADMIN_TOKEN and TW_API_KEYS(_FILE) to the Ray processes' environment (docs/operations.md).
      settings: {}
    runtime_env:
      env_vars:
        TW_LOG_LEVEL: INFO
    deployments:
      - name: TeleWideIngress
        # HTTP, multipart parsing, header probes and validation; no inference. One replica holds one
        # handle queue (see max_queued_requests below); add replicas only when it becomes the limit.
        num_replicas: 1
        max_ongoing_requests: 100
        ray_actor_options:
          num_cpus: 0.5
      - name: TeleWideModel
        autoscaling_config:
          min_replicas: 1
          max_replicas: 8
          # Jobs running or queued per replica that Serve aims for: one job per replica at a time.
          target_ongoing_requests: 1
          upscale_delay_s: 10
          downscale_delay_s: 120
        # One job at a time per replica, as in a single-machine worker: a replica's threads serve one
        # request, and latency stays that of one job.
        max_ongoing_requests: 1
        # Jobs that may wait in the ingress's handle when every replica is busy; one more gets 503 +
        # Retry-After at once (Ray's BackPressureError -> the Overloaded domain error).
        max_queued_requests: 8
        health_check_period_s: 5
        health_check_timeout_s: 30
        graceful_shutdown_timeout_s: 20
        ray_actor_options:
          # CPUs reserved per replica and the torch/OpenCV threads it runs: keep them equal.
          num_cpus: 1
          runtime_env:
            env_vars:
              TW_THREADS_PER_WORKER: "1"
              OMP_NUM_THREADS: "1"
