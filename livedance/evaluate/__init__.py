"""Evaluation: choreography levels L0–L3 (thesis §6.4) and motion quality figures."""
