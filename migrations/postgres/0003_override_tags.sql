-- Overrides keyed by position (or automatic stop) and tag: a session with several tags holds
-- one correspondence per tag at a position, and each can be excluded alone. Existing overrides
-- are tag 0's, the only tag before.
ALTER TABLE correspondence_overrides ADD COLUMN tag BIGINT NOT NULL DEFAULT 0;
ALTER TABLE correspondence_overrides DROP CONSTRAINT correspondence_overrides_pkey;
ALTER TABLE correspondence_overrides ADD PRIMARY KEY (session_id, position, tag);
