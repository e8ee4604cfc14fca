"""throwlab: overhead-throw analysis from two wearable IMUs (upper arm + forearm).

Layout (see docs/architecture.md):
- ``throwlab.motion``  — the pure analysis core (arrays in, frozen results out; no I/O);
- ``throwlab.formats`` — session bundles (x-io CSV + session.json), result JSON;
- ``throwlab.cli``     — the ``throwlab`` command.
"""

from importlib.metadata import PackageNotFoundError, version

try:   # one source: pyproject.toml's version, as installed
    __version__ = version("throwlab")
except PackageNotFoundError:   # run from a checkout that was never installed (bench scripts on sys.path)
    __version__ = "0+unknown"
