-- Issue 12, item 4: bearer tokens end when their user's password changes, and every token expires.
--
-- revoked_reason says why a token stopped working: 'revoked' (its user or an admin revoked it), 'password
-- changed' (its user changed the password), 'password reset' (an admin set a new password), 'deactivated'
-- (an admin deactivated the user). NULL while the token is valid.
--
-- Tokens made before this migration could live for ever (expires_epoch NULL); they now expire 90 days from
-- the upgrade (THROWLAB_TOKEN_DAYS' default), so that no token is valid indefinitely. New tokens always get an
-- expiry (services/auth.py).

ALTER TABLE api_tokens ADD COLUMN revoked_reason TEXT
    CHECK (revoked_reason IS NULL OR revoked_reason IN ('revoked', 'password changed', 'password reset',
                                                         'deactivated'));
UPDATE api_tokens SET revoked_reason = 'revoked' WHERE revoked_at IS NOT NULL;
UPDATE api_tokens SET expires_epoch = CAST(strftime('%s', 'now') AS REAL) + 90 * 86400 WHERE expires_epoch IS NULL;
