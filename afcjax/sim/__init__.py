"""Walking a robot: status codes, one walk (a lax loop of named stages), batches."""
