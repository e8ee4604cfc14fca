"""Password-guessing throttle: every failure past a few makes the next try wait longer, without ever locking
the account's owner out.

Two keys count failed password checks (logins, and the current-password check of a password change):

- **account + address** (the account's email, lower-cased, and the client's address): after
  ``free_failures`` failures, each further one makes that key wait ``base_delay_s``, then twice as long, …
  up to ``max_delay_s``. A try during the wait answers 429 with ``Retry-After`` *before* the password is
  checked (no argon2 time spent, and no answer about the password). A success clears the key. The owner
  logging in from another address is not slowed at all, and from the same address waits at most
  ``max_delay_s`` — never a lock-out.
- **address** (any accounts): the same exponential wait, but only after ``address_free_failures`` failures
  (a clubhouse NAT shares one address), so one address cannot spray guesses over many accounts quickly.
  A success does not clear it (an attacker could log in to their own account to reset it).

A key's failures are forgotten ``forget_s`` after its last failure. The client's address is what the server
sees as the peer: ``X-Forwarded-For`` counts only from the proxies in ``THROWLAB_FORWARDED_ALLOW_IPS``
(uvicorn's ``forwarded_allow_ips``, set up by ``throwlab serve``).

In memory, in the server process: the server is one process (it is the database's single writer), and a
restart forgets the counts — acceptable for a throttle, which only slows.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, TypeVar

from .errors import ServiceError, Unauthorized

T = TypeVar("T")
_MAX_KEYS = 100_000  # bounded memory under a spray of made-up emails


class TooManyAttempts(ServiceError):
    status_code = 429

    def __init__(self, detail: str, retry_after_s: int) -> None:
        super().__init__(detail, retry_after_s=retry_after_s)
        self.headers = {"Retry-After": str(retry_after_s)}


@dataclass(frozen=True)
class ThrottleSettings:
    """How failed password checks slow further tries (see the module docstring)."""

    free_failures: int = 5            #: failures per account + address before the waits start
    base_delay_s: float = 1.0         #: the first wait, s; each further failure doubles it
    max_delay_s: float = 900.0        #: the longest wait, s (15 min)
    forget_s: float = 3600.0          #: a key's failures are forgotten this long after its last one, s
    address_free_failures: int = 100  #: failures per address (all accounts) before its waits start


@dataclass
class _Count:
    failures: int = 0
    last_failure: float = 0.0
    blocked_until: float = 0.0


class LoginThrottle:
    """Counts failed password checks per key; thread-safe (routes run in a thread pool)."""

    def __init__(self, free_failures: int = 5, forget_s: float = 3600.0, *, base_delay_s: float = 1.0,
                 max_delay_s: float = 900.0, address_free_failures: int = 100,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.settings = ThrottleSettings(free_failures=free_failures, base_delay_s=base_delay_s,
                                         max_delay_s=max_delay_s, forget_s=forget_s,
                                         address_free_failures=address_free_failures)
        self._clock = clock
        self._counts: dict[str, _Count] = {}
        self._lock = threading.Lock()

    @classmethod
    def from_settings(cls, settings: ThrottleSettings, clock: Callable[[], float] = time.monotonic) -> "LoginThrottle":
        return cls(settings.free_failures, settings.forget_s, base_delay_s=settings.base_delay_s,
                   max_delay_s=settings.max_delay_s, address_free_failures=settings.address_free_failures,
                   clock=clock)

    @staticmethod
    def _keys(account: str, client: str | None) -> list[tuple[str, bool]]:
        """(key, is the account+address key) for this try."""
        acct = account.strip().lower()
        return [(f"acct:{client or '?'}:{acct}", True)] + ([(f"addr:{client}", False)] if client else [])

    def delay_s(self, failures: int, free: int) -> float:
        """The wait after the ``failures``-th failure of a key allowed ``free`` failures (0 while within)."""
        s = self.settings
        over = failures - free
        return 0.0 if over <= 0 else min(s.max_delay_s, s.base_delay_s * 2.0 ** min(over - 1, 60))

    def _count(self, key: str, now: float) -> _Count | None:
        c = self._counts.get(key)
        if c is not None and now - c.last_failure > self.settings.forget_s:
            del self._counts[key]
            return None
        return c

    def check(self, account: str, client: str | None) -> None:
        """Raise :class:`TooManyAttempts` (429, ``Retry-After``) while this account + address, or this
        address, has to wait."""
        now = self._clock()
        with self._lock:
            for key, is_account in self._keys(account, client):
                c = self._count(key, now)
                if c is not None and c.blocked_until > now:
                    wait = max(1, math.ceil(c.blocked_until - now))
                    who = "this account from your address" if is_account else "your address"
                    raise TooManyAttempts(
                        f"too many wrong passwords for {who}: wait {_words(wait)} and try again (each further "
                        f"wrong password doubles the wait, up to {_words(self.settings.max_delay_s)}; an admin "
                        f"can reset the password)", wait)

    def failed(self, account: str, client: str | None) -> None:
        """Count a failed password check."""
        now = self._clock()
        s = self.settings
        with self._lock:
            for key, is_account in self._keys(account, client):
                c = self._count(key, now) or self._counts.setdefault(key, _Count())
                c.failures += 1
                c.last_failure = now
                c.blocked_until = now + self.delay_s(c.failures,
                                                     s.free_failures if is_account else s.address_free_failures)
            if len(self._counts) > _MAX_KEYS:
                for k in [k for k, c in self._counts.items()
                          if now - c.last_failure > s.forget_s or c.blocked_until <= now]:
                    del self._counts[k]

    def succeeded(self, account: str, client: str | None) -> None:
        """A right password: the account + address key starts again (the address key does not)."""
        with self._lock:
            self._counts.pop(self._keys(account, client)[0][0], None)

    def attempt(self, account: str, client: str | None, check: Callable[[], T]) -> T:
        """Run the password check ``check`` under the throttle: refused while waiting, its
        :class:`Unauthorized` counted as a failure, its success clearing the account's count."""
        self.check(account, client)
        try:
            result = check()
        except Unauthorized:
            self.failed(account, client)
            raise
        self.succeeded(account, client)
        return result


def _words(seconds: float) -> str:
    seconds = math.ceil(seconds)
    if seconds < 120:
        return f"{seconds} s"
    return f"{math.ceil(seconds / 60)} min"
