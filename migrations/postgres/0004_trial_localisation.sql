-- Where each trial's robot pose came from (as migrations/0004 on SQLite), and trial_summary.
ALTER TABLE aquabot_trials ADD COLUMN localisation TEXT;

CREATE VIEW trial_summary AS
SELECT
	s.study_name AS study,
	t.trial_id,
	t.number,
	t.state,
	a.mode,
	a.variant,
	a.task_name AS task,
	a.seed,
	a.backend,
	a.localisation,
	a.policy_kind AS policy,
	a.success,
	a.completion_time_s,
	a.failure_reason,
	v.value,
	(SELECT json_object_agg(p.param_name, p.param_value)::text FROM trial_params p WHERE p.trial_id = t.trial_id) AS params,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'surge') AS surge,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'sway') AS sway,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'heave') AS heave,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'roll') AS roll,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'pitch') AS pitch,
	(SELECT p.param_value FROM trial_params p WHERE p.trial_id = t.trial_id AND p.param_name = 'yaw') AS yaw,
	t.datetime_start,
	t.datetime_complete
FROM trials t
JOIN studies s ON s.study_id = t.study_id
LEFT JOIN aquabot_trials a ON a.trial_id = t.trial_id
LEFT JOIN trial_values v ON v.trial_id = t.trial_id AND v.objective = 0;
