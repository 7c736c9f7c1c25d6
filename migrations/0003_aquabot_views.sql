-- Views for the questions users ask. All read-only; see README "Querying the trial history".

-- One row per trial with its params (as columns and as JSON), outcome and how it was chosen.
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
	a.policy_kind AS policy,
	a.success,
	a.completion_time_s,
	a.failure_reason,
	v.value,
	(SELECT json_group_object(p.param_name, p.param_value) FROM trial_params p WHERE p.trial_id = t.trial_id) AS params,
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

-- Per campaign: how far it is and how well it does.
CREATE VIEW campaign_progress AS
SELECT
	s.study_name AS study,
	st.kind,
	st.episode_budget,
	SUM(t.state = 'COMPLETE') AS complete,
	SUM(t.state = 'RUNNING') AS running,
	SUM(t.state = 'FAIL') AS failed,
	AVG(CASE WHEN t.state = 'COMPLETE' THEN a.success END) AS success_rate,
	MIN(CASE WHEN t.state = 'COMPLETE' AND a.success = 1 THEN a.completion_time_s END) AS best_time_s,
	AVG(CASE WHEN t.state = 'COMPLETE' AND a.success = 1 THEN a.completion_time_s END) AS mean_time_s,
	MAX(t.datetime_complete) AS last_update
FROM studies s
LEFT JOIN aquabot_studies st ON st.study_id = s.study_id
LEFT JOIN trials t ON t.study_id = s.study_id
LEFT JOIN aquabot_trials a ON a.trial_id = t.trial_id
GROUP BY s.study_id;
