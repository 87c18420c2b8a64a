# KubeRay RayService: a Ray cluster of the tele-wide-depth image running the Serve config of
# docker/ray/serve.yaml (inline below as serveConfigV2; keep the two equal, the Ray tests check it).
# KubeRay upgrades the cluster without downtime when this changes, and the in-tree autoscaler adds
# worker pods when Serve asks for replicas that do not fit.
#
#   kubectl apply -f docker/ray/rayservice.yaml
#   kubectl port-forward svc/tele-wide-depth-serve-svc 8000     # then http://127.0.0.1:8000/readyz
#
# The image must contain ray[serve] at the version below (pip install -c constraints.txt '.[ray]') and
# the model store; KubeRay replaces its command with `ray start`.
apiVersion: ray.io/v1
kind: RayService
metadata:
  name: tele-wide-depth
spec:
  serveConfigV2: |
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
  rayClusterConfig:
    rayVersion: "2.61.0"
    enableInTreeAutoscaling: true
    autoscalerOptions:
      idleTimeoutSeconds: 120
    headGroupSpec:
      rayStartParams:
        # The head runs the GCS, the Serve controller, a proxy and the dashboard (KubeRay deploys the
        # config through it), no replicas.
        num-cpus: "0"
        dashboard-host: 0.0.0.0
      template:
        spec:
          containers:
            - name: ray-head
              image: tele-wide-depth:latest
              imagePullPolicy: IfNotPresent
              resources:
                requests: {cpu: "1", memory: 4Gi}
                limits: {cpu: "2", memory: 4Gi}
              ports:
                - {containerPort: 6379, name: gcs-server}
                - {containerPort: 8265, name: dashboard}
                - {containerPort: 10001, name: client}
                - {containerPort: 8000, name: serve}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 1
        minReplicas: 1
        maxReplicas: 8
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: tele-wide-depth:latest
                imagePullPolicy: IfNotPresent
                # 4 CPUs: three model replicas (1 CPU, 1 thread each) and the ingress (0.5 CPU) per pod.
                # Ray reads the CPU limit; memory: ~0.5 GiB per replica with the shipped store.
                resources:
                  requests: {cpu: "4", memory: 8Gi}
                  limits: {cpu: "4", memory: 8Gi}
