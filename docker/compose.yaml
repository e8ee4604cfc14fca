# docker compose -f docker/compose.yaml up --build      (from the repository root)
# The dashboard on http://127.0.0.1:8000; the database, raw uploads and secret key in the named volume.
services:
  throwlab:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: throwlab:latest
    ports:
      - "127.0.0.1:8000:8000"     # this machine only; put a TLS proxy in front for other machines
    volumes:
      - throwlab-data:/data
    environment:
      THROWLAB_ADMIN_EMAIL: "admin@localhost"
      # THROWLAB_ADMIN_PASSWORD: set one here (or in an .env file), else the generated one is in the log
      # THROWLAB_FORWARDED_ALLOW_IPS: the proxy's address, to trust its X-Forwarded-For
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=4).status != 200)"]
      interval: 30s
      timeout: 5s
      start_period: 30s
      retries: 3
    stop_signal: SIGTERM
    stop_grace_period: 30s         # the running analysis job goes back to the queue, live streams are closed
    restart: unless-stopped

volumes:
  throwlab-data:
