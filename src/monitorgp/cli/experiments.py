"""Commands on experiments (filled in below)."""
