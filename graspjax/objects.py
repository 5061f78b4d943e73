"""placeholder: filled in by the objects work."""

__all__: list[str] = []
