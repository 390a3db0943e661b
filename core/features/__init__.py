"""Per-obstacle, per-timestamp tables: annotation labels and model features, keyed as the paper's
feature store is: road-test id + obstacle id + timestamp, one table per sub-key (model family)."""
