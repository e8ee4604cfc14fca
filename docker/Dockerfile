# throwlab server image: the wheel built from this checkout, run as a non-root user, data in a volume.
#   docker build -f docker/Dockerfile -t throwlab .        (from the repository root)
#   docker run -p 8000:8000 -v throwlab-data:/data throwlab
# or docker compose -f docker/compose.yaml up. The first admin's password is printed in the log unless
# THROWLAB_ADMIN_PASSWORD is set. Back up with: docker exec <container> throwlab backup /data/backup-<date>

FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml setup.py README.md LICENSE ./
COPY backend ./backend
COPY frontend ./frontend
RUN pip wheel --no-cache-dir --no-deps -w /dist .

FROM python:3.11-slim
COPY --from=build /dist/ /tmp/dist/
RUN pip install --no-cache-dir /tmp/dist/*.whl && rm -rf /tmp/dist \
    && useradd --create-home --uid 10001 throwlab && mkdir /data && chown throwlab /data
USER throwlab
WORKDIR /data
ENV THROWLAB_DB=/data/throwlab.db \
    THROWLAB_LOG_FORMAT=json \
    PYTHONUNBUFFERED=1
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status != 200)"]
STOPSIGNAL SIGTERM
CMD ["throwlab", "serve", "--host", "0.0.0.0", "--port", "8000"]
