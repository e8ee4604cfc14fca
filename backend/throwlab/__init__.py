"""throwlab: overhead-throw analysis from two wearable IMUs (upper arm + forearm).

Layout (see docs/architecture.md):
- ``throwlab.motion``  — the pure analysis core (arrays in, frozen results out; no I/O);
- ``throwlab.formats`` — session bundles (x-io CSV + session.json), result JSON;
- ``throwlab.cli``     — the ``throwlab`` command.
"""

__version__ = "0.1.0"
