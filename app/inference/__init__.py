"""Model loading, per-network inference, the fusion-mode pipeline and the worker pool."""
