"""``throwlab token``: a bearer token for scripts from an email and password (the login, its CSRF token and
``POST /api/v1/auth/tokens`` in one step). The password comes from ``THROWLAB_PASSWORD`` or a prompt (never an
argument: it would stay in the shell's history and the process list); the token alone goes to stdout."""

from __future__ import annotations

import argparse
import getpass
import os
import sys
import time

API = "/api/v1"


def _fail(message: str) -> int:
    print(f"throwlab: error: {message}", file=sys.stderr)
    return 2


def cmd_token(args: argparse.Namespace) -> int:
    import httpx

    password = os.environ.get("THROWLAB_PASSWORD")
    if password is None:
        if not sys.stdin.isatty():
            return _fail("set THROWLAB_PASSWORD or run this in a terminal to be asked for the password")
        password = getpass.getpass(f"password for {args.email}: ")
    base = args.server.rstrip("/") + API
    try:
        with httpx.Client(base_url=base, timeout=30.0) as c:
            r = c.post("/auth/login", json={"email": args.email, "password": password})
            if r.status_code != 200:
                return _fail(f"{args.server}: login refused ({r.status_code}): {_detail(r)}")
            body = {"name": args.name} | ({"expires_days": args.days} if args.days is not None else {})
            t = c.post("/auth/tokens", json=body, headers={"X-CSRF-Token": r.json()["csrf_token"]})
            if t.status_code != 201:
                return _fail(f"{args.server}: no token ({t.status_code}): {_detail(t)}")
            c.post("/auth/logout", headers={"X-CSRF-Token": r.json()["csrf_token"]})
    except httpx.HTTPError as e:
        return _fail(f"{args.server}: {e}")
    token = t.json()
    expires = token.get("expires_epoch")
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime(expires)) if expires else "never"
    print(token["token"])
    print(f"token {token['name']!r} for {args.email}, expires {when}; send it as: Authorization: Bearer <token>",
          file=sys.stderr)
    return 0


def _detail(r) -> str:
    try:
        return str(r.json().get("detail"))
    except ValueError:
        return r.text[:200]


def add_token_parser(subparsers) -> None:
    t = subparsers.add_parser("token", help="create a bearer token for scripts from a login",
                              description="Log in to a throwlab server and create a bearer token (printed alone on "
                              "stdout). The password is read from THROWLAB_PASSWORD or asked for.")
    t.add_argument("email")
    t.add_argument("--server", default=os.environ.get("THROWLAB_SERVER", "http://127.0.0.1:8000"),
                   help="the server's address (default: $THROWLAB_SERVER or http://127.0.0.1:8000)")
    t.add_argument("--name", default="script", help="a name to recognise the token by (default: script)")
    t.add_argument("--days", type=float, default=None, help="its lifetime in days (default: the server's)")
    t.set_defaults(func=cmd_token)
