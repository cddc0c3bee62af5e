"""World files shipped with the package (TOML)."""
