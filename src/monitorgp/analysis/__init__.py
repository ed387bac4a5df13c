"""Analysis: measures of behaviour, per-cell summaries, figures."""
