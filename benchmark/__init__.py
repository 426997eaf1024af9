"""The harness: ``jdr bench``, leaderboards, reports, citations, the studies and the release (uses jdr and datagen)."""
