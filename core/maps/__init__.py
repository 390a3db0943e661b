"""Area maps: the lane graph, its import formats and indexed spatial queries."""
