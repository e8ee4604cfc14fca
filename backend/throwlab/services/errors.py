"""Errors of the service layer; the API turns each into its status code and ``{"detail": ..., **extra}``."""

from __future__ import annotations


class ServiceError(Exception):
    status_code = 400

    def __init__(self, detail: str, **extra) -> None:
        super().__init__(detail)
        self.detail = detail
        self.extra = extra


class Unauthorized(ServiceError):
    status_code = 401


class Forbidden(ServiceError):
    """The object is visible to the user but the action is not theirs to take."""

    status_code = 403


class NotFound(ServiceError):
    """Absent, or outside the user's scope: the same answer, so ids do not leak."""

    status_code = 404


class Conflict(ServiceError):
    status_code = 409


class TooLarge(ServiceError):
    status_code = 413


class UnsupportedFile(ServiceError):
    status_code = 415


class Invalid(ServiceError):
    status_code = 422


class Unavailable(ServiceError):
    status_code = 503
