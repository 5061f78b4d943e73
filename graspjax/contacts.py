"""placeholder: filled in by the contacts work."""

__all__: list[str] = []
