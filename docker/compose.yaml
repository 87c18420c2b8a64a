# docker compose -f docker/compose.yaml up --build
services:
  tele-wide:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: tele-wide-depth:latest
    ports:
      - "8000:8000"
    environment:
      TW_WORKERS: "1"
      TW_THREADS_PER_WORKER: "2"
      TW_QUEUE_SIZE: "8"
      TW_REQUEST_TIMEOUT_S: "60"
      # Who may call what (docs/operations.md): management stays closed and the API open unless these are
      # set, from the shell or a secrets file, e.g. TW_ADMIN_TOKEN: ${TW_ADMIN_TOKEN:?set it} and
      # TW_API_KEYS_FILE: /run/secrets/tw-api-keys (an empty value is refused at start-up).
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 4g
    restart: unless-stopped
