"""sinks room."""
