"""Analysis jobs: the persistent queue (:mod:`.queue`), what workers run (:mod:`.worker`), and the server-side
runner that feeds a process pool from the queue (:mod:`.runner`)."""
