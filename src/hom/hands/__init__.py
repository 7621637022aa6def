"""Hand descriptions and configs: vendor hands by search path, the project's own generated."""
