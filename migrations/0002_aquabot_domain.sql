-- AquaBot's own tables, keyed by Optuna's study_id / trial_id. Optuna ignores them.

-- Every spec text a campaign ran with, once per distinct content.
CREATE TABLE aquabot_specs (
	spec_id INTEGER PRIMARY KEY,
	sha256 TEXT NOT NULL UNIQUE,
	kind TEXT NOT NULL CHECK (kind IN ('task', 'experiment')),
	path TEXT NOT NULL,
	text TEXT NOT NULL,
	created_at DATETIME NOT NULL
);

-- One row per study that AquaBot created: what kind of campaign, from which specs.
CREATE TABLE aquabot_studies (
	study_id INTEGER PRIMARY KEY REFERENCES studies (study_id),
	kind TEXT NOT NULL,
	experiment_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	task_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	episode_budget INTEGER,
	created_at DATETIME NOT NULL
);

-- One row per trial: how it ran and how it ended.
CREATE TABLE aquabot_trials (
	trial_id INTEGER PRIMARY KEY REFERENCES trials (trial_id),
	-- explore | exploit | eval | sweep | manual
	mode TEXT NOT NULL,
	seed INTEGER NOT NULL,
	-- sim | mavlink | bridge | external
	backend TEXT NOT NULL,
	task_name TEXT,
	task_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	policy_kind TEXT,
	checkpoint_sha256 TEXT,
	variant TEXT,
	-- filled when the trial ends
	success INTEGER CHECK (success IN (0, 1)),
	completion_time_s REAL,
	failure_reason TEXT,
	episode_duration_s REAL
);

-- Phase changes, detections, faults: the story of an episode.
CREATE TABLE aquabot_events (
	event_id INTEGER PRIMARY KEY,
	trial_id INTEGER NOT NULL REFERENCES trials (trial_id),
	t_s REAL NOT NULL,
	kind TEXT NOT NULL,
	detail TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX ix_aquabot_events_trial ON aquabot_events (trial_id);

-- Telemetry at the configured rate: pose in the pool frame, velocity in the body frame,
-- gripper opening (0 closed .. 1 open) and the 8-D action actually applied.
CREATE TABLE aquabot_telemetry (
	trial_id INTEGER NOT NULL REFERENCES trials (trial_id),
	step INTEGER NOT NULL,
	t_s REAL NOT NULL,
	x_m REAL, y_m REAL, z_m REAL,
	roll_rad REAL, pitch_rad REAL, yaw_rad REAL,
	u_mps REAL, v_mps REAL, w_mps REAL,
	gripper_opening REAL,
	action TEXT,
	PRIMARY KEY (trial_id, step)
) WITHOUT ROWID;
