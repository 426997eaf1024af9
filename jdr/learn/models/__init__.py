"""Network definitions, one module per model, pure PyTorch and without weights (imported on use)."""

__all__: list[str] = []
