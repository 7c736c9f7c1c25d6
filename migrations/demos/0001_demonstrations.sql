-- A demonstration dataset (one SQLite file per dataset, e.g. runs/demos/grasping.db): what the
-- demonstrator saw and did during the task's stages, enough to train behaviour cloning and to
-- replay an episode through the simulator.

CREATE TABLE demo_episodes (
	episode_id INTEGER PRIMARY KEY,
	task_name TEXT NOT NULL,
	task_sha256 TEXT NOT NULL,
	-- the simulator seed the episode ran with (replay uses it)
	seed INTEGER NOT NULL,
	-- scripted_expert | teleop
	source TEXT NOT NULL,
	success INTEGER NOT NULL CHECK (success IN (0, 1)),
	completion_time_s REAL,
	frame_hz REAL NOT NULL,
	action_hz REAL NOT NULL,
	created_at DATETIME NOT NULL
);

-- Camera frames at frame_hz, JPEG-encoded, per camera.
CREATE TABLE demo_frames (
	episode_id INTEGER NOT NULL REFERENCES demo_episodes (episode_id) ON DELETE CASCADE,
	camera TEXT NOT NULL,
	idx INTEGER NOT NULL,
	-- seconds since the first stage began; captured_s is when the image was exposed
	t_s REAL NOT NULL,
	captured_s REAL NOT NULL,
	width INTEGER NOT NULL,
	height INTEGER NOT NULL,
	jpeg BLOB NOT NULL,
	PRIMARY KEY (episode_id, camera, idx)
) WITHOUT ROWID;

-- Actions and proprioception at action_hz.
CREATE TABLE demo_steps (
	episode_id INTEGER NOT NULL REFERENCES demo_episodes (episode_id) ON DELETE CASCADE,
	idx INTEGER NOT NULL,
	t_s REAL NOT NULL,
	stage INTEGER NOT NULL,
	-- the 8-D action as sent (before speed scaling), JSON array
	action TEXT NOT NULL,
	gripper_opening REAL NOT NULL,
	gripper_rate REAL NOT NULL,
	roll_rad REAL NOT NULL,
	pitch_rad REAL NOT NULL,
	yaw_rad REAL NOT NULL,
	depth_m REAL NOT NULL,
	-- the pose estimate (pool frame)
	x_m REAL NOT NULL,
	y_m REAL NOT NULL,
	z_m REAL NOT NULL,
	PRIMARY KEY (episode_id, idx)
) WITHOUT ROWID;
