# CPU image of the tele-wide depth service with the shipped model_store/.
#   docker build -f docker/Dockerfile -t tele-wide-depth:latest .
#   docker run -p 8000:8000 tele-wide-depth:latest
# For Ray Serve / KubeRay (docker/ray/rayservice.yaml) build with the ray extra:
#   docker build -f docker/Dockerfile --build-arg EXTRAS=ray -t tele-wide-depth:latest .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
# The CPU wheel index keeps the image free of the multi-GB CUDA build of torch.
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ARG EXTRAS=""

WORKDIR /srv
COPY pyproject.toml constraints.txt README.md ./
COPY app ./app
COPY model_store ./model_store
COPY docker/ray ./docker/ray
RUN pip install --extra-index-url "$TORCH_INDEX" -c constraints.txt ".${EXTRAS:+[$EXTRAS]}" \
 && useradd --system --uid 10001 --home /srv tele \
 && chown -R tele /srv

USER tele
EXPOSE 8000
ENV TW_MODEL_STORE=/srv/model_store
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
  CMD python -c "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status != 200)"
CMD ["python", "-m", "app", "serve", "--host", "0.0.0.0", "--port", "8000"]
