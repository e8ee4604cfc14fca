"""The password policy, after NIST SP 800-63B (§3.1.1.2, "memorized secrets"): length, not common, not the
account's own email or name — and no composition rules (no "one digit, one capital": they make passwords
harder to remember, not to guess).

A new password (an account created, changed by its user or reset by an admin) must:

- have 8 to 256 characters (:data:`MIN_CHARS`, :data:`MAX_CHARS`; at most 1024 bytes in UTF-8). The maximum is
  checked first, before anything is hashed: argon2 over a 10 MB password costs ~0.8 s, so an unbounded one is
  a denial of service. Every character counts, spaces and any Unicode included;
- not be only spaces, one character repeated (``aaaaaaaa``) or a run of consecutive characters
  (``abcdefgh``, ``98765432``);
- not be one of the 8,354 passwords of 8 or more characters among the 20,000 most common ones
  (``data/common-passwords.txt``, compared lower-cased; its source and licence are in
  ``data/common-passwords.LICENSE``);
- not be the account's email address, the part of it before the ``@``, its name, or "throwlab".

A login may send up to :data:`MAX_LOGIN_CHARS` characters (passwords set before this policy may be longer
than 256); anything longer is refused before hashing too.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from .errors import Invalid

MIN_CHARS = 8
MAX_CHARS = 256
MAX_LOGIN_CHARS = 1024
COMMON_PASSWORDS_FILE = Path(__file__).with_name("data") / "common-passwords.txt"
_SERVICE_WORDS = frozenset({"throwlab", "throw lab", "throw-lab"})


@lru_cache(maxsize=1)
def common_passwords() -> frozenset[str]:
    """The lower-cased common passwords (read once, ~0.5 MB in memory)."""
    with open(COMMON_PASSWORDS_FILE, encoding="utf-8") as f:
        return frozenset(line.rstrip("\n") for line in f if line.strip())


def _is_run(password: str) -> bool:
    """One character repeated, or consecutive code points up or down (``abcdefgh``, ``87654321``)."""
    steps = {ord(b) - ord(a) for a, b in zip(password, password[1:])}
    return len(steps) == 1 and steps <= {-1, 0, 1}


def password_problem(password: str, email: str = "", name: str = "") -> str | None:
    """Why ``password`` may not be used as a new password for the account (``email``, ``name``), in words a
    coach understands; None when it is fine."""
    if len(password) > MAX_CHARS:
        return (f"a password may have at most {MAX_CHARS} characters (this one has {len(password)}); a few "
                f"unrelated words make a strong one")
    if len(password) < MIN_CHARS:
        return f"a password needs at least {MIN_CHARS} characters (this one has {len(password)})"
    if not password.strip():
        return "a password cannot be only spaces"
    folded = password.strip().lower()
    if _is_run(folded):
        return ("a password cannot be one character repeated or a run like 'abcdefgh' or '12345678': these "
                "are guessed first")
    if folded in common_passwords():
        return ("this password is on the list of the most common passwords, which attackers try first: "
                "choose another (a few unrelated words make a strong one)")
    email = email.strip().lower()
    own = {email, email.partition("@")[0], name.strip().lower(), name.replace(" ", "").strip().lower()}
    if folded in (own - {""}):
        return "a password cannot be your email address or your name"
    if folded in _SERVICE_WORDS:
        return "a password cannot be the name of this service"
    return None


def check_new_password(password: str, email: str = "", name: str = "") -> None:
    """Raise :class:`Invalid` (422) with the reason when ``password`` breaks the policy."""
    problem = password_problem(password, email, name)
    if problem is not None:
        raise Invalid(problem, field="password")
