-- What the demonstrator meant, where it differs from what was executed: in DAgger episodes the
-- policy being trained drives and the scripted expert labels every step. JSON array like
-- `action`; NULL means the label is the executed action. Training learns the label; replay
-- executes `action`, so a replay still reproduces the recorded trajectory.
ALTER TABLE demo_steps ADD COLUMN label TEXT;
