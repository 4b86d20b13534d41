-- Overrides keyed by position (or automatic stop) and tag: a session with several tags holds
-- one correspondence per tag at a position, and each can be excluded alone. Existing overrides
-- are tag 0's, the only tag before.
CREATE TABLE correspondence_overrides_by_tag (
    session_id  TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    position    INTEGER NOT NULL,
    tag         INTEGER NOT NULL DEFAULT 0,
    state       TEXT NOT NULL CHECK (state IN ('excluded', 'dropped')),
    PRIMARY KEY (session_id, position, tag)
);
INSERT INTO correspondence_overrides_by_tag (session_id, position, tag, state)
    SELECT session_id, position, 0, state FROM correspondence_overrides;
DROP TABLE correspondence_overrides;
ALTER TABLE correspondence_overrides_by_tag RENAME TO correspondence_overrides;
