"""Server settings, read from the environment (prefix ``THROWLAB_``) by pydantic-settings.

==============================  ===============================================================================
variable                        meaning (default)
==============================  ===============================================================================
``THROWLAB_DB``                 the SQLite file (``throwlab.db`` in the working directory)
``THROWLAB_DATA_DIR``           the data folder: raw files, the secret key, the server lock (``<db stem>-data``
                                beside the database, e.g. ``throwlab-data/``); created on first start
``THROWLAB_SECRET_KEY``         signs CSRF tokens; when unset, generated once and kept in
                                ``<data dir>/secret_key`` (mode 0600)
``THROWLAB_MAX_UPLOAD_MB``      largest request body accepted, MB (200); larger ones get 413
``THROWLAB_MAX_MEMBER_MB``      largest file of a bundle once unpacked, MB (256: ~40 min of a 1 kHz sensor file);
                                a zip member declaring more is refused (422) before it is unpacked, one that
                                unpacks to more is cut off there
``THROWLAB_MAX_UNPACKED_MB``    largest bundle once unpacked, all its files together, MB (512)
``THROWLAB_MAX_BUNDLE_FILES``   most entries of a bundle zip, or files of an upload (100; at most 1000)
``THROWLAB_MAX_SAMPLES``        most samples of one sensor in a session (2 000 000: 33 min at 1 kHz; an analysis
                                needs ~0.7 kB per sample)
``THROWLAB_WORKERS``            analysis worker processes (CPU count − 1, at least 1); the pool has one more
                                process so that upload validation never waits behind an analysis
``THROWLAB_JOB_LEASE_S``        a running job's lease (30 s), renewed every lease/4 by the server; a job whose
                                lease ran out (its server died) is queued again
``THROWLAB_JOB_MAX_ATTEMPTS``   interrupted runs before a job is failed for good (3)
``THROWLAB_RAW_GC_INTERVAL_S``  how often raw files no session refers to are collected, s (3600; also at start)
``THROWLAB_RAW_GC_GRACE_S``     the age a file no session refers to must have before it is collected, s (3600):
                                longer than any upload or live session's end takes between writing its files
                                and committing them
``THROWLAB_SESSION_HOURS``      browser login lifetime (336 = 14 days)
``THROWLAB_COOKIE_SECURE``      mark cookies ``Secure`` (false; set it behind HTTPS)
``THROWLAB_LOGIN_MAX_FAILURES`` wrong passwords (logins and password changes) per account and client address
                                before each further one makes the next try wait (5): 1 s, 2 s, 4 s, … up to
                                ``THROWLAB_LOGIN_MAX_DELAY_S``; tries during the wait get 429 + ``Retry-After``
``THROWLAB_LOGIN_DELAY_S``      the first wait, s (1); each further wrong password doubles it
``THROWLAB_LOGIN_MAX_DELAY_S``  the longest wait, s (900: the owner is slowed, never locked out)
``THROWLAB_LOGIN_ADDRESS_FAILURES``  wrong passwords from one client address, any accounts, before its tries
                                wait in the same way (100: several people may share one address)
``THROWLAB_LOGIN_WINDOW_S``     a count is forgotten this long after its last wrong password, s (3600)
``THROWLAB_FORWARDED_ALLOW_IPS`` the reverse proxies whose ``X-Forwarded-For`` / ``X-Forwarded-Proto`` are
                                believed, comma-separated addresses or networks (empty: none, the TCP peer is
                                the client — the default, so nobody can pick their own address for the login
                                throttle). ``throwlab serve`` hands it to uvicorn; when running uvicorn
                                yourself, give it ``--forwarded-allow-ips`` the same way (uvicorn's own
                                default trusts 127.0.0.1)
``THROWLAB_TOKEN_DAYS``         lifetime of a new bearer token when its request names none, days (90)
``THROWLAB_TOKEN_MAX_DAYS``     the longest lifetime a token may ask for, days (365; at most 3650); tokens never
                                live for ever. A password change or reset revokes all of the user's tokens
``THROWLAB_ADMIN_EMAIL``        the first admin, created when the database has no users (``admin@localhost``)
``THROWLAB_ADMIN_PASSWORD``     their password; when unset, one is generated and printed once at that start
``THROWLAB_FRONTEND_DIR``       static dashboard served at ``/`` (the repository's ``frontend/`` if it has an
                                ``index.html``; otherwise ``/`` redirects to ``/docs``)
``THROWLAB_LIVE_DIR``           raw stream files of live sessions while they record (``<data dir>/live``); each
                                goes into the raw store when its session ends
``THROWLAB_LIVE_BUFFER_MB``     received live bytes a session holds before they are on disk (8); a source
                                sending faster waits (back-pressure on its websocket or serial port)
``THROWLAB_LIVE_SERIAL_PORTS``  the device paths a server-side serial source may open, comma-separated shell
                                patterns (``/dev/ttyUSB*,/dev/ttyACM*,/dev/ttyS*,/dev/ttyAMA*,/dev/rfcomm*,
                                /dev/serial/by-id/*,/dev/serial/by-path/*``): never terminals such as
                                ``/dev/pts/*``
``THROWLAB_TEST_WORKER_STAGE_DELAY_S``  **tests only**: the worker sleeps this long at every progress stage of an
                                analysis (0 = off), so a test can kill the server while a job is running
==============================  ===============================================================================
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

SECRET_KEY_FILE = "secret_key"
#: The longest lifetime a bearer token can have, whatever the settings say (days: ten years).
TOKEN_DAYS_LIMIT = 3650.0


def _default_workers() -> int:
    return max(1, (os.cpu_count() or 2) - 1)


class ServerSettings(BaseSettings):
    """Everything the server reads from its environment; see the module docstring for each variable."""

    model_config = SettingsConfigDict(env_prefix="THROWLAB_", extra="ignore")

    db: Path = Path("throwlab.db")
    data_dir: Path | None = None
    secret_key: SecretStr | None = None
    max_upload_mb: float = Field(200.0, gt=0)
    max_member_mb: float = Field(256.0, gt=0)
    max_unpacked_mb: float = Field(512.0, gt=0)
    max_bundle_files: int = Field(100, ge=2, le=1000)  # 4 SQL variables per file in one INSERT (limit 32766)
    max_samples: int = Field(2_000_000, ge=100)
    workers: int = Field(default_factory=_default_workers, ge=1, le=64)
    job_lease_s: float = Field(30.0, gt=0.5)
    job_max_attempts: int = Field(3, ge=1)
    raw_gc_interval_s: float = Field(3600.0, gt=0)
    raw_gc_grace_s: float = Field(3600.0, ge=1.0)
    session_hours: float = Field(24.0 * 14, gt=0)
    cookie_secure: bool = False
    login_max_failures: int = Field(5, ge=1)
    login_delay_s: float = Field(1.0, gt=0, le=3600)
    login_max_delay_s: float = Field(900.0, gt=0, le=86400)
    login_address_failures: int = Field(100, ge=1)
    login_window_s: float = Field(3600.0, gt=0)
    forwarded_allow_ips: str = ""
    token_days: float = Field(90.0, gt=0, le=TOKEN_DAYS_LIMIT)
    token_max_days: float = Field(365.0, gt=0, le=TOKEN_DAYS_LIMIT)
    admin_email: str = "admin@localhost"
    admin_password: SecretStr | None = None
    frontend_dir: Path | None = None
    live_dir: Path | None = None
    live_buffer_mb: float = Field(8.0, gt=0, le=1024)
    live_serial_ports: str = ("/dev/ttyUSB*,/dev/ttyACM*,/dev/ttyS*,/dev/ttyAMA*,/dev/rfcomm*,/dev/serial/by-id/*,"
                              "/dev/serial/by-path/*")
    test_worker_stage_delay_s: float = Field(0.0, ge=0)

    @model_validator(mode="after")
    def _token_days_within_the_maximum(self) -> "ServerSettings":
        if self.token_days > self.token_max_days:
            raise ValueError(f"THROWLAB_TOKEN_DAYS ({self.token_days:g}) is longer than THROWLAB_TOKEN_MAX_DAYS "
                             f"({self.token_max_days:g})")
        return self

    @property
    def data_path(self) -> Path:
        """The data folder (explicit, or ``<db stem>-data`` beside the database)."""
        if self.data_dir is not None:
            return self.data_dir
        return self.db.parent / f"{self.db.stem}-data"

    @property
    def live_path(self) -> Path:
        """The folder of live sessions' raw stream files (explicit, or ``<data dir>/live``)."""
        return self.live_dir if self.live_dir is not None else self.data_path / "live"

    @property
    def live_serial_patterns(self) -> tuple[str, ...]:
        """``THROWLAB_LIVE_SERIAL_PORTS`` as a tuple of shell patterns."""
        return tuple(p.strip() for p in self.live_serial_ports.split(",") if p.strip())

    @property
    def login_throttle(self):
        """The login throttle's settings (:class:`throwlab.services.login_throttle.ThrottleSettings`)."""
        from throwlab.services.login_throttle import ThrottleSettings

        return ThrottleSettings(free_failures=self.login_max_failures, base_delay_s=self.login_delay_s,
                                max_delay_s=self.login_max_delay_s, forget_s=self.login_window_s,
                                address_free_failures=self.login_address_failures)

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def bundle_limits(self):
        """What an uploaded bundle may hold (:class:`throwlab.formats.bundle.BundleLimits`)."""
        from throwlab.formats.bundle import BundleLimits

        return BundleLimits(max_member_bytes=int(self.max_member_mb * 1024 * 1024),
                            max_total_bytes=int(self.max_unpacked_mb * 1024 * 1024),
                            max_members=self.max_bundle_files, max_samples=self.max_samples)

    def prepare(self) -> "ServerSettings":
        """Create the data folder and the database's folder; return settings with a secret key.

        The data folder is made mode 0700 whatever the umask (and so is the database's folder if it is created
        here; an existing one is the administrator's). The key is ``THROWLAB_SECRET_KEY`` if set, else read
        from ``<data dir>/secret_key``, else generated there (created with mode 0600, never overwritten; an
        existing one made 0600)."""
        from throwlab.store.lock import make_private_dir, make_private_file

        make_private_dir(self.data_path)
        if not self.db.parent.exists():
            make_private_dir(self.db.parent)
        if self.secret_key is not None and self.secret_key.get_secret_value():
            return self
        path = self.data_path / SECRET_KEY_FILE
        if not path.exists():
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:
                pass
            else:
                with os.fdopen(fd, "w") as f:
                    f.write(secrets.token_urlsafe(48) + "\n")
        make_private_file(path)
        key = path.read_text().strip()
        if not key:
            raise RuntimeError(f"{path} is empty; delete it to generate a new secret key")
        return self.model_copy(update={"secret_key": SecretStr(key)})
