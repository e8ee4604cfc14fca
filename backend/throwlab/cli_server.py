"""``throwlab serve`` and ``throwlab demo``: register them with :func:`add_server_parsers`.

Heavy imports (FastAPI, uvicorn, numpy) happen inside the commands. Exit codes: 0 after a clean stop, 2 when
the server cannot start (port taken, data folder used by another server, bad settings).
"""

from __future__ import annotations

import argparse
import os
import secrets
import shutil
import socket
import sys
import tempfile
from pathlib import Path

from .logs import configure_logging

EPILOG_SERVE = """\
Settings come from the environment (THROWLAB_DB, THROWLAB_DATA_DIR, THROWLAB_SECRET_KEY, THROWLAB_MAX_UPLOAD_MB,
THROWLAB_WORKERS, THROWLAB_ADMIN_EMAIL / THROWLAB_ADMIN_PASSWORD, …; see throwlab/settings.py); options here
override them. On first start the database and its data folder (<db stem>-data beside it: raw files, secret
key) are created and the first admin is made (its password printed unless THROWLAB_ADMIN_PASSWORD is set).
API under /api/v1, interactive docs at /docs.

example:  throwlab serve --db /srv/throwlab/team.db --host 0.0.0.0 --port 8000
"""


def _fail(message: str) -> int:
    print(f"throwlab: error: {message}", file=sys.stderr)
    return 2


def _port_free(host: str, port: int) -> str | None:
    """None if ``host:port`` can be bound, else the reason."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        return f"cannot resolve host {host!r}: {exc}"
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            return f"cannot listen on {host}:{port} ({exc.strerror}); is another server running? try --port"
    return None


def _url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}"


def _run(settings, host: str, port: int, log_level: str) -> int:
    import uvicorn

    from .api.main import create_app
    from .store.lock import ServerLock, ServerLockError

    problem = _port_free(host, port)
    if problem:
        return _fail(problem)
    try:
        ServerLock(settings.prepare().data_path).acquire().release()
    except ServerLockError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(f"cannot prepare the data folder {settings.data_path}: {exc}")
    proxies = settings.forwarded_allow_ips.strip()  # X-Forwarded-For only from these (none by default)
    # THROWLAB_LOG_FORMAT=json: uvicorn's own records go through the same JSON handler (logs.configure_logging)
    json_logs = (os.environ.get("THROWLAB_LOG_FORMAT") or "text").strip().lower() == "json"
    extra = {"log_config": None} if json_logs else {}
    uvicorn.run(create_app(settings), host=host, port=port, log_level=log_level, workers=1,
                proxy_headers=bool(proxies), forwarded_allow_ips=proxies or None, **extra)
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from .settings import ServerSettings

    overrides = {k: v for k, v in (("db", args.db), ("workers", args.workers)) if v is not None}
    try:
        settings = ServerSettings(**overrides)
    except ValidationError as exc:
        return _fail(f"bad settings: {exc}")
    print(f"throwlab server: {_url(args.host, args.port)} (docs at /docs); database {settings.db.resolve()}, "
          f"data folder {settings.data_path.resolve()}", file=sys.stderr, flush=True)
    # the server tells what it does at info unless told otherwise (--log-level / THROWLAB_LOG_LEVEL)
    level = getattr(args, "log_level", None) or os.environ.get("THROWLAB_LOG_LEVEL") or "info"
    try:
        configure_logging(level)
    except ValueError as exc:
        return _fail(str(exc))
    return _run(settings, args.host, args.port, level.strip().lower())


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import describe, seed_demo
    from .settings import ServerSettings

    if args.dir is not None and Path(args.dir).exists() and any(Path(args.dir).iterdir()):
        return _fail(f"{args.dir} is not empty; the demo starts from a fresh database in a new or empty folder")
    folder = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="throwlab-demo-"))
    from .services.passwords import password_problem

    password = args.password or secrets.token_urlsafe(9)
    problem = password_problem(password, "admin@demo", "Demo Admin")
    if problem:
        return _fail(f"--password: {problem}")
    try:
        problem = _port_free(args.host, args.port)
        if problem:
            return _fail(problem)
        settings = ServerSettings(db=folder / "demo.db", data_dir=folder / "demo-data", admin_email="admin@demo")
        print(f"throwlab demo: seeding a fresh database in {folder}", flush=True)
        summary = seed_demo(settings, password, progress=lambda m: print(m, flush=True))
        print(describe(summary, _url(args.host, args.port)), flush=True)
        return _run(settings, args.host, args.port, "warning")
    finally:
        if args.dir is None:
            shutil.rmtree(folder, ignore_errors=True)


def _db_settings(db: Path | None):
    from .settings import ServerSettings

    return ServerSettings(**({"db": db} if db is not None else {}))


def cmd_backup(args: argparse.Namespace) -> int:
    from .store.backup import BackupError, backup

    settings = _db_settings(args.db)
    try:
        s = backup(settings.db, settings.data_path, args.out)
    except (BackupError, OSError) as exc:
        return _fail(str(exc))
    print(f"backup of {settings.db} → {s.path}: {s.sessions} sessions, {s.throws} throws, {s.raw_files} raw files "
          f"({s.raw_bytes / 1e6:.1f} MB), {s.live_files} live stream(s), the secret key")
    return 0


def cmd_restore(args: argparse.Namespace) -> int:
    from .store.backup import BackupError, restore

    settings = _db_settings(args.db)
    try:
        s = restore(args.backup, settings.db, settings.data_path)
    except (BackupError, OSError) as exc:
        return _fail(str(exc))
    print(f"restored {args.backup} → {settings.db} (data folder {settings.data_path}): {s.sessions} sessions, "
          f"{s.throws} throws, {s.raw_files} raw files; start it with: throwlab serve --db {settings.db}")
    return 0


def add_server_parsers(subparsers) -> None:
    """Register ``serve``, ``demo``, ``backup`` and ``restore`` on the ``throwlab`` command's subparsers."""
    s = subparsers.add_parser("serve", help="run the server: uploads, analysis jobs, the JSON API",
                              description="Run the throwlab server (FastAPI on uvicorn) on an embedded SQLite "
                              "database.", epilog=EPILOG_SERVE, formatter_class=argparse.RawDescriptionHelpFormatter)
    s.add_argument("--db", type=Path, default=None, metavar="PATH",
                   help="the SQLite file (default: $THROWLAB_DB or ./throwlab.db)")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    s.add_argument("--workers", type=int, default=None, metavar="N",
                   help="analysis worker processes (default: $THROWLAB_WORKERS or CPU count - 1)")
    s.set_defaults(func=cmd_serve)
    d = subparsers.add_parser("demo", help="serve a fresh demo database seeded from the simulator",
                              description="Seed a fresh database with a simulated team (two coaches, a staff "
                              "member, four players with three weeks of sessions and throws, a few flags), print "
                              "the URL and the logins, and serve it. The data is removed on exit unless --dir "
                              "is given.")
    d.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    d.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    d.add_argument("--dir", default=None, metavar="DIR",
                   help="keep the demo database in DIR (new or empty) instead of a temporary folder")
    d.add_argument("--password", default=None, help="the demo users' password (default: a random one, printed)")
    d.set_defaults(func=cmd_demo)
    b = subparsers.add_parser("backup", help="back up a server's database, raw files and key (while it runs)",
                              description="Write a consistent backup of the database (SQLite's online backup API: "
                              "safe while the server runs), every raw file it references, live streams and the "
                              "secret key into a new folder, with a manifest. A plain cp of the database while "
                              "the server runs can lose its newest data.")
    b.add_argument("out", type=Path, metavar="OUT_DIR", help="a new (or empty) folder for the backup")
    b.add_argument("--db", type=Path, default=None, metavar="PATH",
                   help="the server's SQLite file (default: $THROWLAB_DB or ./throwlab.db)")
    b.set_defaults(func=cmd_backup)
    r = subparsers.add_parser("restore", help="restore a backup as a new database and data folder",
                              description="Put a backup made by 'throwlab backup' in place as a database that does "
                              "not exist yet (and its data folder beside it), then check it against the "
                              "backup's manifest. Start 'throwlab serve --db PATH' on it afterwards.")
    r.add_argument("backup", type=Path, metavar="BACKUP_DIR")
    r.add_argument("--db", type=Path, required=True, metavar="PATH", help="the new SQLite file (must not exist)")
    r.set_defaults(func=cmd_restore)


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (until ``throwlab.cli`` registers these): ``python -m throwlab.cli_server demo``."""
    p = argparse.ArgumentParser(prog="throwlab")
    add_server_parsers(p.add_subparsers(dest="command", required=True, metavar="COMMAND"))
    args = p.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
