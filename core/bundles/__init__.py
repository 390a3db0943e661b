"""Model bundles: the versioned archive a vehicle pulls (docs/bundle-format.md)."""
