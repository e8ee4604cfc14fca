"""Failed-login throttling: password guessing against one account, or from one client, is stopped early.

A sliding window per key (the account's email, and the client's address): once ``max_failures`` failed
logins fall within ``window_s``, further attempts for that key are refused with 429 and ``Retry-After``
*before* the password is checked — so guessing cannot go on, and a refused attempt costs no argon2 time.
A successful login clears its account's window. The client address gets a larger allowance
(``max_failures × client_factor``): several people may share one (a clubhouse NAT).

In memory, in the server process: the server is one process (it is the database's single writer), and a
restart forgets the windows — acceptable for a throttle (it never locks an account for good).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Callable

from .errors import ServiceError


class TooManyAttempts(ServiceError):
    status_code = 429

    def __init__(self, detail: str, retry_after_s: int) -> None:
        super().__init__(detail, retry_after_s=retry_after_s)
        self.headers = {"Retry-After": str(retry_after_s)}


class LoginThrottle:
    """Counts failed logins per key in a sliding window; thread-safe (routes run in a thread pool)."""

    def __init__(self, max_failures: int = 10, window_s: float = 900.0, client_factor: int = 5,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.max_failures, self.window_s, self.client_factor = max_failures, window_s, client_factor
        self._clock = clock
        self._failures: dict[str, collections.deque] = {}
        self._lock = threading.Lock()

    @staticmethod
    def _keys(email: str, client: str | None) -> list[tuple[str, int]]:
        return [(f"email:{email.strip().lower()}", 1)] + ([(f"client:{client}", 0)] if client else [])

    def _recent(self, key: str, now: float) -> collections.deque:
        q = self._failures.setdefault(key, collections.deque())
        while q and q[0] <= now - self.window_s:
            q.popleft()
        return q

    def check(self, email: str, client: str | None) -> None:
        """Raise TooManyAttempts when this account or client has too many recent failures."""
        now = self._clock()
        with self._lock:
            for key, is_account in self._keys(email, client):
                limit = self.max_failures if is_account else self.max_failures * self.client_factor
                q = self._recent(key, now)
                if len(q) >= limit:
                    wait = max(1, math.ceil(q[len(q) - limit] + self.window_s - now))
                    who = "this account" if is_account else "your address"
                    raise TooManyAttempts(
                        f"too many failed logins for {who}: try again in {math.ceil(wait / 60)} min (or ask an "
                        f"admin to reset the password)", wait)

    def failed(self, email: str, client: str | None) -> None:
        now = self._clock()
        with self._lock:
            for key, _ in self._keys(email, client):
                self._recent(key, now).append(now)
            if len(self._failures) > 100_000:  # bounded memory under a spray of made-up emails
                for k in [k for k, q in self._failures.items() if not q or q[-1] <= now - self.window_s]:
                    del self._failures[k]

    def succeeded(self, email: str) -> None:
        with self._lock:
            self._failures.pop(self._keys(email, None)[0][0], None)
