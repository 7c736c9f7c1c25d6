-- AquaBot's own tables, keyed by Optuna's study_id / trial_id (as migrations/0002 on SQLite).

CREATE TABLE aquabot_specs (
	spec_id SERIAL PRIMARY KEY,
	sha256 TEXT NOT NULL UNIQUE,
	kind TEXT NOT NULL CHECK (kind IN ('task', 'experiment')),
	path TEXT NOT NULL,
	text TEXT NOT NULL,
	created_at TIMESTAMP WITHOUT TIME ZONE NOT NULL
);

CREATE TABLE aquabot_studies (
	study_id INTEGER PRIMARY KEY REFERENCES studies (study_id),
	kind TEXT NOT NULL,
	experiment_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	task_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	episode_budget BIGINT,
	created_at TIMESTAMP WITHOUT TIME ZONE NOT NULL
);

CREATE TABLE aquabot_trials (
	trial_id INTEGER PRIMARY KEY REFERENCES trials (trial_id),
	mode TEXT NOT NULL,
	seed BIGINT NOT NULL,
	backend TEXT NOT NULL,
	task_name TEXT,
	task_spec_id INTEGER REFERENCES aquabot_specs (spec_id),
	policy_kind TEXT,
	checkpoint_sha256 TEXT,
	variant TEXT,
	success INTEGER CHECK (success IN (0, 1)),
	completion_time_s DOUBLE PRECISION,
	failure_reason TEXT,
	episode_duration_s DOUBLE PRECISION
);

CREATE TABLE aquabot_events (
	event_id BIGSERIAL PRIMARY KEY,
	trial_id INTEGER NOT NULL REFERENCES trials (trial_id),
	t_s DOUBLE PRECISION NOT NULL,
	kind TEXT NOT NULL,
	detail TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX ix_aquabot_events_trial ON aquabot_events (trial_id);

CREATE TABLE aquabot_telemetry (
	trial_id INTEGER NOT NULL REFERENCES trials (trial_id),
	step INTEGER NOT NULL,
	t_s DOUBLE PRECISION NOT NULL,
	x_m DOUBLE PRECISION, y_m DOUBLE PRECISION, z_m DOUBLE PRECISION,
	roll_rad DOUBLE PRECISION, pitch_rad DOUBLE PRECISION, yaw_rad DOUBLE PRECISION,
	u_mps DOUBLE PRECISION, v_mps DOUBLE PRECISION, w_mps DOUBLE PRECISION,
	gripper_opening DOUBLE PRECISION,
	action TEXT,
	PRIMARY KEY (trial_id, step)
);
