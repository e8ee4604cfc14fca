"""Service functions: what the routes call. Each takes a database handle and a :class:`~.scope.Scope` (the
current user's reach) and knows nothing of HTTP; errors are :mod:`.errors` exceptions the API maps to status
codes. Access rules live in :mod:`.scope` and every query that returns athletes' data goes through it."""
