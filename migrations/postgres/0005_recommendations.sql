-- What a self-learning study recommends running now (as migrations/0005 on SQLite).
CREATE TABLE aquabot_recommendations (
	recommendation_id SERIAL PRIMARY KEY,
	study_id INTEGER NOT NULL REFERENCES studies (study_id),
	trials_used INTEGER NOT NULL,
	method TEXT NOT NULL,
	params TEXT NOT NULL,
	predicted_value DOUBLE PRECISION,
	predicted_success DOUBLE PRECISION,
	predicted_time_s DOUBLE PRECISION,
	created_at TIMESTAMP WITHOUT TIME ZONE NOT NULL,
	UNIQUE (study_id, trials_used)
);
