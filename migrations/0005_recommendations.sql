-- What a self-learning study recommends running now: the failure-aware model's minimum of the
-- expected value (failures at their value), fitted to every COMPLETE trial of the study that was
-- not a confirmation, with its spread counted against it. One row per fit (trials_used), so the
-- recommendation after 60 trials and after 120 both stay; the latest is the study's.
CREATE TABLE aquabot_recommendations (
	recommendation_id INTEGER PRIMARY KEY,
	study_id INTEGER NOT NULL REFERENCES studies (study_id),
	-- COMPLETE trials the model was fitted to
	trials_used INTEGER NOT NULL,
	-- the model that recommends (failure_aware)
	method TEXT NOT NULL,
	-- JSON object: axis -> gain
	params TEXT NOT NULL,
	-- the model's expected value, chance of success and time given success there
	predicted_value REAL,
	predicted_success REAL,
	predicted_time_s REAL,
	created_at DATETIME NOT NULL,
	UNIQUE (study_id, trials_used)
);
