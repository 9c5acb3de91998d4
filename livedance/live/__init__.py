"""live room."""
