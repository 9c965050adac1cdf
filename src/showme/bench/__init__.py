"""The benchmark: experiment grid, executors, resumable results store (``showme bench``)."""
