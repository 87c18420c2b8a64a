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
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 4g
    restart: unless-stopped
