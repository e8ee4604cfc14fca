"""The JSON API (FastAPI): :func:`throwlab.api.main.create_app` builds it; routes by domain in ``routes/``."""
