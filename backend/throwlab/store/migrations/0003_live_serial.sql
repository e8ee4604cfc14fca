-- A live session's server-side serial source is remembered while it runs, so a server that restarts (a crash,
-- an update, the machine rebooting) opens the same port again by itself: the bullpen's receiver keeps
-- streaming into the session without anyone at the dashboard. Set when a source is started, cleared when it is
-- stopped from the dashboard or the API; a server shutting down leaves it set.

ALTER TABLE live_streams ADD COLUMN serial_port TEXT;
ALTER TABLE live_streams ADD COLUMN serial_baudrate INTEGER CHECK (serial_baudrate IS NULL OR serial_baudrate > 0);
