"""Learning: the demonstration dataset schema, its recorder and the `collect` pipeline (DESIGN §8)."""
