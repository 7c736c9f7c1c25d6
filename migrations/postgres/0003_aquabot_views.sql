-- The views users query (as migrations/0003 on SQLite, in PostgreSQL's dialect).

CREATE VIEW campaign_progress AS
SELECT
	s.study_name AS study,
	st.kind,
	st.episode_budget,
	COUNT(*) FILTER (WHERE t.state = 'COMPLETE') AS complete,
	COUNT(*) FILTER (WHERE t.state = 'RUNNING') AS running,
	COUNT(*) FILTER (WHERE t.state = 'FAIL') AS failed,
	AVG(CASE WHEN t.state = 'COMPLETE' THEN a.success END) AS success_rate,
	MIN(CASE WHEN t.state = 'COMPLETE' AND a.success = 1 THEN a.completion_time_s END) AS best_time_s,
	AVG(CASE WHEN t.state = 'COMPLETE' AND a.success = 1 THEN a.completion_time_s END) AS mean_time_s,
	MAX(t.datetime_complete) AS last_update
FROM studies s
LEFT JOIN aquabot_studies st ON st.study_id = s.study_id
LEFT JOIN trials t ON t.study_id = s.study_id
LEFT JOIN aquabot_trials a ON a.trial_id = t.trial_id
GROUP BY s.study_id, s.study_name, st.kind, st.episode_budget;
