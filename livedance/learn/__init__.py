"""learn room."""
