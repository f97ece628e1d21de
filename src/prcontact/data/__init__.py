"""The contact dataset: schema, campaign storage, validated loading."""
